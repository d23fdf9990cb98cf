"""Evaluation runs: N episodes of one agent on one env from the protocol's test seeds,
parallel across worker processes, each episode's record written atomically as it
finishes, resumable after a kill (finished seeds are skipped, none repeated or lost).

Run folder layout::

    <out>/run.json               what is evaluated (env, track, agent, its config hash and
                                 checkpoint sha256, executor): a resumed run must match it
    <out>/episodes/<seed>.json   one record per finished episode
    <out>/results.json           the assembled results (written last)
    <out>/memory/<seed>/         with ``record_memory``: the episode's memory trace
                                 (``tfp_bench.harness.memory_trace``), written before its record
    <out>/videos/<seed>.mp4      with ``video=N``: the first N test seeds filmed
                                 (``tfp_bench.harness.video``), written before their records
    <out>/.lock                  held while an evaluation runs in the folder

A stopped run (Ctrl-C, SIGTERM, a kill) keeps every episode that finished, and its workers
exit with it (``tfp_bench.harness.workers``). An episode whose agent raises does not stop the
others: they are all written, then :class:`EpisodeError` names the failed seeds, and the
same evaluation run again runs only those. An episode file that cannot be used is set
aside as ``<name>.bad`` with a warning and its episode is run again.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import traceback
from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from contextlib import suppress
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tfp_bench.core.io import write_json_atomic
from tfp_bench.core.seeds import test_seeds
from tfp_bench.harness.eval_config import EvalConfig, run_identity
from tfp_bench.harness.memory_trace import write_trace
from tfp_bench.harness.results import build_results, code_version
from tfp_bench.harness.run_folder import (  # noqa: F401  (load_records and the others are used from here too)
    EpisodeFileWarning,
    check_run_folder,
    load_records,
    locked,
    read_record,
    remove_partial_writes,
)
from tfp_bench.harness.session import Session
from tfp_bench.harness.video import write_video
from tfp_bench.harness.workers import die_with_parent, sigterm_raises, stop_pool


@dataclass(frozen=True)
class EpisodeFailure:
    """An episode that raised: its seed, the exception as ``Type: message``, where it was
    raised (``file:line in function``, empty when unknown) and the formatted traceback."""

    seed: int
    error: str
    where: str = ""
    traceback: str = ""

    @classmethod
    def of(cls, seed: int, exc: BaseException, where: bool = True) -> EpisodeFailure:
        frames = traceback.extract_tb(exc.__traceback__) if where else []
        at = f"{frames[-1].filename}:{frames[-1].lineno} in {frames[-1].name}" if frames else ""
        return cls(int(seed), f"{type(exc).__name__}: {exc}", at, "".join(traceback.format_exception(exc)))

    def __str__(self) -> str:
        return f"{self.seed} ({self.error}{', at ' + self.where if self.where else ''})"


class EpisodeError(ValueError):
    """Episodes of an evaluation raised. Every other episode was written, and running the
    same evaluation again runs only the failed seeds. ``failures``: one
    :class:`EpisodeFailure` per failed seed, in seed order."""

    def __init__(self, message: str, failures: tuple[EpisodeFailure, ...] = ()) -> None:
        super().__init__(message)
        self.failures = tuple(failures)

    def __reduce__(self):
        return type(self), (str(self), self.failures)

    @classmethod
    def of(cls, cfg: EvalConfig, failures: list[EpisodeFailure], written: int, total: int, out: Path) -> EpisodeError:
        failures = sorted(failures, key=lambda f: f.seed)
        shown = "; ".join(str(f) for f in failures[:3]) + (f"; and {len(failures) - 3} more" if len(failures) > 3 else "")
        which = "seed " if len(failures) == 1 else f"{len(failures)} seeds: "
        return cls(f"agent {cfg.agent!r} on {cfg.env_id} failed on {which}{shown}. {written} of the {total} episodes "
                   f"are written in {out}; fix the cause and run the same evaluation again: only the missing "
                   "seed(s) will run", tuple(failures))


class _Runner:
    """Runs episodes of ``cfg`` on one session. After an episode raises, the next one
    starts on a newly built session, so nothing of the failed episode reaches it: every
    record stays what a run without the failure gives."""

    def __init__(self, cfg: EvalConfig, out: Path, session: Session | None = None) -> None:
        self.cfg, self.out, self._session = cfg, Path(out), session

    def session(self) -> Session:
        if self._session is None:
            self._session = _build_session(self.cfg)
        return self._session

    def run(self, seed: int) -> tuple[dict[str, Any] | None, EpisodeFailure | None]:
        """(record, None), or (None, failure) when the episode raised. The episode's trace
        and video, when asked for, are written before the record is returned."""
        try:
            session = self.session()
            session.chunked.film(self.cfg.filmed(seed))
            record, rollout = session.run_episode(seed)
            if self.cfg.record_memory:
                write_trace(self.out, seed, *session.trace(rollout),
                            meta={"agent": self.cfg.agent, "env_id": self.cfg.env_id, "track": self.cfg.track,
                                  "checkpoint": session.agent.checkpoint_path()})
            if self.cfg.filmed(seed):
                write_video(self.out, seed, session.chunked.frames, session.chunked.episode_schedule, record)
            return record, None
        except Exception as exc:  # noqa: BLE001  (any error of the agent or env: reported with its seed)
            failure = EpisodeFailure.of(seed, exc)
        if self._session is not None:
            with suppress(Exception):  # a session a failed episode left behind may not close cleanly
                self._session.close()
            self._session = None
        return None, failure

    def close(self) -> None:
        if self._session is not None:
            self._session.close()
            self._session = None


def _build_session(cfg: EvalConfig) -> Session:
    return Session.build(cfg.env_id, cfg.track, cfg.agent, cfg.executor, cfg.agent_options, cfg.perturbation,
                         record_memory=cfg.record_memory, render=cfg.video > 0)


_RUNNER: _Runner | None = None  # per worker process


def _init_worker(cfg: EvalConfig, out: Path, parent_pid: int | None = None) -> None:
    """Set up a worker process: one torch thread, the session built now (a worker that
    cannot build one fails at its start), and, given the evaluating process's pid, an
    exit as soon as that process is gone."""
    global _RUNNER
    if parent_pid is not None:
        die_with_parent(parent_pid)
    import torch

    torch.set_num_threads(1)  # one core per worker: no oversubscription
    _RUNNER = _Runner(cfg, out)
    _RUNNER.session()


def _run_seed(seed: int) -> tuple[dict[str, Any] | None, EpisodeFailure | None]:
    return _RUNNER.run(seed)


def _run_in_workers(cfg: EvalConfig, out: Path, todo: list[int], finish: Callable[[dict[str, Any]], None],
                    fail: Callable[[EpisodeFailure], None]) -> None:
    """Run the seeds ``todo`` across spawn worker processes, handing each outcome to
    ``finish`` (a record) or ``fail`` as it comes. On any exception here, Ctrl-C and
    SIGTERM included, the workers are stopped at once."""
    pool = ProcessPoolExecutor(max_workers=min(cfg.workers, len(todo)), mp_context=mp.get_context("spawn"),
                               initializer=_init_worker, initargs=(cfg, out, os.getpid()))
    futures: dict[Future, int] = {}
    try:
        futures = {pool.submit(_run_seed, s): s for s in todo}
        for fut in as_completed(futures):
            try:
                record, failure = fut.result()
            except Exception as exc:  # noqa: BLE001  (BrokenProcessPool: a worker was killed or crashed)
                record, failure = None, EpisodeFailure.of(futures[fut], exc, where=False)
            if failure is None:
                finish(record)
            else:
                fail(failure)
    except BaseException:
        stop_pool(pool)
        raise
    pool.shutdown()


def evaluate(cfg: EvalConfig, out: str | Path,
             on_episode: Callable[[dict[str, Any]], None] | None = None) -> dict[str, Any]:
    """Run (or resume) an evaluation into folder ``out``; return the results document.

    Raises :class:`EpisodeError` (a ValueError) after the other episodes when some raised,
    and :class:`~tfp_bench.harness.workers.Terminated` (a KeyboardInterrupt) on SIGTERM; either
    way every finished episode is written and no worker is left running."""
    out = Path(out)
    code = code_version()  # the code the episodes run with, read before they run
    with sigterm_raises():
        runner = _Runner(cfg, out, _build_session(cfg))  # builds the agent early: bad names fail fast
        try:
            with locked(out):
                return _evaluate_locked(cfg, out, runner, code, on_episode)
        finally:
            runner.close()


def _evaluate_locked(cfg: EvalConfig, out: Path, runner: _Runner, code: dict[str, Any],
                     on_episode: Callable[[dict[str, Any]], None] | None) -> dict[str, Any]:
    """:func:`evaluate`'s work, in a run folder no other evaluation uses."""
    remove_partial_writes(out)
    seeds = test_seeds(cfg.episodes)
    done = load_records(out)
    check_run_folder(out, run_identity(cfg, runner.session().agent), len(done))
    todo = [s for s in seeds if s not in done or cfg.outputs_missing(out, s)]
    failures: list[EpisodeFailure] = []

    def finish(rec: dict[str, Any]) -> None:
        write_json_atomic(out / "episodes" / f"{rec['seed']}.json", rec)
        done[rec["seed"]] = rec
        if on_episode is not None:
            on_episode(rec)

    if cfg.workers == 1 or len(todo) <= 1:
        for s in todo:
            rec, failure = runner.run(s)
            if failure is None:
                finish(rec)
            else:
                failures.append(failure)
    else:
        _run_in_workers(cfg, out, todo, finish, failures.append)
    if failures:
        raise EpisodeError.of(cfg, failures, sum(s in done for s in seeds), len(seeds), out)
    session = runner.session()
    agent = session.agent
    results = build_results(
        env_id=cfg.env_id, max_episode_steps=int(session.chunked.env.spec.max_episode_steps),
        track=cfg.track, agent_name=cfg.agent, agent_config=agent.config(),
        checkpoint=agent.checkpoint_path(), privileged=agent.privileged,
        executor_params=cfg.executor.to_dict(), control_dt=session.chunked.control_dt,
        seeds=seeds, episodes=[done[s] for s in seeds], code=code, perturbation=cfg.perturbation,
        weights_sha256=agent.weights_sha256())
    write_json_atomic(out / "results.json", results)
    return results
