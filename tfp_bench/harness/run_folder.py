"""A run folder of an evaluation: reading its episode records back (setting aside those
that cannot be used), checking that it belongs to the run being resumed, and locking it
while a run writes into it. The layout is in ``tfp_bench.harness.evaluation``'s docstring.
"""

from __future__ import annotations

import json
import os
import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from tfp_bench.core.io import remove_stray_temps, write_json_atomic
from tfp_bench.harness.results import EPISODE_FIELDS

try:
    import fcntl
except ImportError:  # not a POSIX system: run folders are not locked
    fcntl = None


class EpisodeFileWarning(UserWarning):
    """An episode file of a run folder could not be used; it was set aside and its episode
    will run again."""


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


#: field -> (what it must be, check) for the fields of an episode record
_FIELD_CHECKS: dict[str, tuple[str, Callable[[Any], bool]]] = {
    "seed": ("an integer", _is_int), "success": ("true or false", lambda v: isinstance(v, bool)),
    "steps": ("an integer", _is_int), "queries": ("an integer", _is_int), "dt_mean": ("a number", _is_number),
    "dt_std": ("a number", _is_number), "dt_cv": ("a number", _is_number),
    "failure_tag": ("a string or null", lambda v: v is None or isinstance(v, str)), "stage": ("an integer", _is_int),
}
_JSON_TYPES = {dict: "an object", list: "an array", str: "a string", bool: "a boolean", type(None): "null",
               int: "a number", float: "a number"}


def read_record(path: Path) -> tuple[dict[str, Any] | None, str]:
    """(record, "") when ``path`` is a usable episode file, else (None, what is wrong)."""
    if not path.is_file():
        return None, "not a regular file"
    try:
        rec = json.loads(path.read_bytes().decode("utf-8"))
    except UnicodeDecodeError as exc:
        return None, f"not UTF-8 text (byte {exc.object[exc.start]:#04x} at offset {exc.start})"
    except json.JSONDecodeError as exc:
        return None, f"not JSON ({exc.msg} at line {exc.lineno} column {exc.colno})"
    except OSError as exc:
        return None, f"unreadable ({exc.strerror or exc})"
    if not isinstance(rec, dict):
        return None, f"holds {_JSON_TYPES.get(type(rec), type(rec).__name__)}, expected an object (an episode record)"
    missing = [k for k in EPISODE_FIELDS if k not in rec]
    if missing:
        return None, f"missing field(s) {', '.join(missing)}"
    for k, v in rec.items():
        what, ok = _FIELD_CHECKS.get(k, ("", lambda _: True))
        if not ok(v):
            return None, f"field {k!r} is {json.dumps(v)[:60]}, expected {what}"
    if path.name != f"{rec['seed']}.json":
        return None, f"it holds seed {rec['seed']}, which belongs in {rec['seed']}.json"
    return rec, ""


def _set_aside(path: Path, problem: str) -> Path:
    """Rename an unusable episode file to ``<name>.bad`` (``.bad2``, ... when taken), with
    a warning naming it; return the new path."""
    dest, n = path.with_name(f"{path.name}.bad"), 1
    while dest.exists() or dest.is_symlink():
        n += 1
        dest = path.with_name(f"{path.name}.bad{n}")
    try:
        path.rename(dest)
    except OSError as exc:
        raise ValueError(f"episode file {path} cannot be used ({problem}) nor set aside ({exc.strerror or exc}); "
                         "move or delete it") from exc
    warnings.warn(f"episode file {path} cannot be used ({problem}); set aside as {dest.name}, its episode will run "
                  "again", EpisodeFileWarning, stacklevel=3)
    return dest


def load_records(out: Path) -> dict[int, dict[str, Any]]:
    """Finished episode records of a run folder, by seed. A file that cannot be used (see
    :func:`read_record`) is set aside as ``<name>.bad`` with an :class:`EpisodeFileWarning`,
    so that its episode runs again."""
    records = {}
    for p in sorted((Path(out) / "episodes").glob("*.json")):
        rec, problem = read_record(p)
        if rec is None:
            _set_aside(p, problem)
        else:
            records[rec["seed"]] = rec
    return records


@contextmanager
def locked(out: Path) -> Iterator[None]:
    """Hold ``<out>/.lock`` for the block, or raise ValueError when another evaluation
    holds it: two runs in one folder would repeat each other's seeds, and one could clear
    the other's half-written files. The lock goes with its process, however it ends."""
    out.mkdir(parents=True, exist_ok=True)
    if fcntl is None:
        yield
        return
    fd = os.open(out / ".lock", os.O_RDWR | os.O_CREAT, 0o666)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "unknown"
            raise ValueError(f"run folder {out} is in use by another evaluation (process {holder}); wait for it to "
                             "end, or evaluate into another --out") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        yield
    finally:
        os.close(fd)


def check_run_folder(out: Path, identity: dict[str, Any], n_records: int) -> None:
    """Refuse to resume a run folder whose episodes came from a different run; write the
    identity of a new one."""
    path = out / "run.json"
    if path.exists():
        try:
            stored = json.loads(path.read_bytes().decode("utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ValueError(f"run folder {out}: cannot read {path.name} ({exc}); delete the folder or pick "
                             "another --out") from exc
        if not isinstance(stored, dict):
            raise ValueError(f"run folder {out}: {path.name} holds {_JSON_TYPES.get(type(stored), 'something')}, "
                             "expected an object; delete the folder or pick another --out")
        diff = sorted(k for k in set(stored) | set(identity) if stored.get(k) != identity.get(k))
        if diff:
            parts = [f"{k}: folder has {stored.get(k)!r}, this run has {identity.get(k)!r}"
                     for k in diff if k != "executor"] + (["executor settings differ"] if "executor" in diff else [])
            detail = "; ".join(parts)
            raise ValueError(f"run folder {out} holds {n_records} episode(s) of a different run ({detail}); "
                             "evaluate into another --out, or delete the folder to start over")
        return
    if n_records:
        raise ValueError(f"run folder {out} holds {n_records} episode(s) but no {path.name}, so they cannot be "
                         "checked against this run; evaluate into another --out, or delete the folder")
    write_json_atomic(path, identity)


def remove_partial_writes(out: Path) -> list[Path]:
    """Delete what writes killed before their rename left in the run folder (call it only
    under :func:`locked`, when no write can be under way)."""
    return remove_stray_temps(out) + remove_stray_temps(out / "episodes")
