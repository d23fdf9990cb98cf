"""Worker processes that never outlive the run that started them, and SIGTERM taken like
Ctrl-C, so that a stopped evaluation keeps its finished episodes and leaves nothing behind.

Why a killed parent used to leave its spawn workers running: an idle worker blocks
reading the pool's task queue, and every worker holds that queue's write end too, so it
never sees the queue close. The multiprocessing resource tracker, in turn, runs until the
last holder of its pipe has exited, and the workers hold it. So each worker asks the
kernel for SIGKILL when its parent dies (Linux ``prctl(PR_SET_PDEATHSIG)``) and also
polls its parent's pid from a thread (any POSIX system); once the workers are gone, the
tracker reads end-of-file and exits by itself.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import threading
import time
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager

PR_SET_PDEATHSIG = 1  # from <linux/prctl.h>


class Terminated(KeyboardInterrupt):
    """The run got SIGTERM; raised in the main thread, so it unwinds like Ctrl-C."""


def die_with_parent(parent_pid: int, poll_s: float = 0.5) -> None:
    """Make this process exit when ``parent_pid`` (its parent) is gone.

    Also ignores SIGINT: a Ctrl-C reaches the whole process group, and the parent, not
    each worker, decides what to stop (it stops the workers itself).
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # The kernel's "parent" is the thread that started this process; a pool starts its
    # workers from the thread that submits to it, which waits for them in evaluate.
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(PR_SET_PDEATHSIG, ctypes.c_ulong(signal.SIGKILL), ctypes.c_ulong(0), ctypes.c_ulong(0),
                       ctypes.c_ulong(0))
        except (OSError, AttributeError):  # no usable libc: the watchdog below still works
            pass
    if os.getppid() != parent_pid:  # the parent died before the kernel was asked to tell us
        os._exit(1)
    threading.Thread(target=_watch_parent, args=(parent_pid, poll_s), name="parent-watchdog", daemon=True).start()


def _watch_parent(parent_pid: int, poll_s: float) -> None:
    while os.getppid() == parent_pid:  # an orphan is re-parented, so its parent pid changes
        time.sleep(poll_s)
    os._exit(1)


@contextmanager
def sigterm_raises() -> Iterator[None]:
    """Within the block, SIGTERM raises :class:`Terminated` in the main thread (once; a
    second SIGTERM during the clean-up is ignored). The previous handler is restored after.
    Does nothing outside the main thread, where handlers cannot be set, nor where SIGTERM
    is ignored (as Python leaves an ignored SIGINT ignored)."""
    if (threading.current_thread() is not threading.main_thread()
            or signal.getsignal(signal.SIGTERM) is signal.SIG_IGN):
        yield
        return

    def handler(signum, frame):
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        raise Terminated(f"stopped by {signal.Signals(signum).name}")

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def stop_pool(pool: ProcessPoolExecutor, grace_s: float = 5.0) -> None:
    """Stop a pool now: drop the work that has not started and end the workers (SIGTERM,
    then SIGKILL after ``grace_s``), waiting for nothing they were running."""
    # The pool has no public way to end running work before Python 3.14's
    # terminate_workers, hence its processes and manager thread are taken from it here.
    procs = list((getattr(pool, "_processes", None) or {}).values())
    manager = getattr(pool, "_executor_manager_thread", None)
    pool.shutdown(wait=False, cancel_futures=True)  # the manager cancels what has not started
    for p in procs:
        p.terminate()
    deadline = time.monotonic() + grace_s
    for p in procs:
        p.join(max(0.0, deadline - time.monotonic()))
        if p.is_alive():
            p.kill()
            p.join()
    if manager is not None:
        # it closes the pool's pipes once it sees the workers gone; joined here, that is
        # over before the interpreter's exit hook would write to one of them
        manager.join(max(0.0, deadline - time.monotonic()))
