"""Memory traces: what an agent's memory did at every query of an evaluated episode, with
the env's privileged event labels, stored in the run folder for the analyses of
``tfp_bench.analysis`` (``tfp-bench eval --record-memory``). The agent never reads them.

Layout, one TensorDict memmap folder per episode::

    <run>/memory/<seed>/            TensorDict.memmap (batch_size [])
    <run>/memory/<seed>/events.json {"names": [...], "agent": ..., "keys": [...]}

Entries of an episode's TensorDict (T queries, N events):
    dt (T,) seconds since the previous query; query_step (T,) the control step each query
    was made at; stage (T,) the env's privileged stage seen at the query; success (T,);
    h (T, Dh) the belief after the query's update (agents with a memory); ``x`` (T, Dx),
    ``state`` (T, Ds), ``tau``/``k``/``g`` (T, Dh) where the agent gives them
    (``Agent.introspection``); event_chunk (N,) the query whose chunk was running when
    the event happened and event_step (N,) its control step, named by ``events.json``'s
    ``names`` in the same order.

A trace is written whole or not at all (a temporary folder renamed into place), before
the episode's record, so a finished record of a recording run always has its trace.
"""

from __future__ import annotations

import json
import os
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase

from tfp_bench.harness.run_folder import load_records

TRACE_DIR = "memory"
INTROSPECT_KEY = "introspect"


@dataclass(frozen=True)
class Trace:
    """One episode's memory trace (see the module doc for the entries)."""

    seed: int
    data: TensorDictBase
    names: tuple[str, ...]
    success: bool
    meta: dict[str, Any]

    @property
    def queries(self) -> int:
        return int(self.data["dt"].shape[0])

    def get(self, key: str) -> np.ndarray | None:
        """An entry as a NumPy array, or None when the trace has none."""
        return self.data[key].numpy() if key in self.data.keys() else None

    def event_queries(self) -> np.ndarray:
        """(N,) the label query of each event: the first query after it (the one whose
        observation first shows its outcome; T when it happened in the last chunk)."""
        return self.data["event_chunk"].numpy() + 1


def trace_of(rollout: TensorDictBase, events: list[tuple[int, int, str]], schedule: list[tuple[int, float]]
             ) -> tuple[TensorDict, tuple[str, ...]]:
    """An episode's trace from its rollout (batch [T], ``tfp_bench.harness.session``), the
    executor's ``episode_events`` and ``episode_schedule``."""
    t = rollout.batch_size[0]
    steps = np.concatenate([[0], np.cumsum([e for e, _ in schedule])[:-1]]).astype(np.int64)[:t]
    out = {"dt": rollout["dt"].reshape(t).float(), "query_step": torch.as_tensor(steps),
           "stage": rollout["stage"].reshape(t).long() if "stage" in rollout.keys() else torch.zeros(t, dtype=torch.long),
           "success": rollout["success"].reshape(t).bool() if "success" in rollout.keys()
           else torch.zeros(t, dtype=torch.bool),
           "event_chunk": torch.as_tensor([q for q, _, _ in events], dtype=torch.long),
           "event_step": torch.as_tensor([s for _, s, _ in events], dtype=torch.long)}
    if "memory" in rollout.keys():
        out["h"] = rollout["memory"].float()
    if INTROSPECT_KEY in rollout.keys():
        for key, value in rollout[INTROSPECT_KEY].items():
            out[key] = value.float()
    return TensorDict(out, batch_size=[]), tuple(name for _, _, name in events)


def trace_path(run_dir: str | Path, seed: int) -> Path:
    return Path(run_dir) / TRACE_DIR / str(int(seed))


def has_trace(run_dir: str | Path, seed: int) -> bool:
    return (trace_path(run_dir, seed) / "events.json").is_file()


def write_trace(run_dir: str | Path, seed: int, data: TensorDict, names: tuple[str, ...],
                meta: dict[str, Any]) -> Path:
    """Write one episode's trace atomically (an existing one is replaced)."""
    final = trace_path(run_dir, seed)
    tmp = final.with_name(f".{final.name}.tmp{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    data.memmap(prefix=str(tmp))
    (tmp / "events.json").write_text(json.dumps({"names": list(names), **meta}, sort_keys=True))
    if final.exists():
        shutil.rmtree(final)
    os.replace(tmp, final)
    return final


#: what a trace folder may hold: the dtypes a trace writes, and at most this many bytes per entry
TRACE_DTYPES: dict[str, np.dtype] = {"torch.float32": np.dtype("<f4"), "torch.int64": np.dtype("<i8"),
                                     "torch.bool": np.dtype("bool")}
MAX_ENTRY_BYTES = 256 * 2**20
MAX_JSON_BYTES = 4 * 2**20
_PER_QUERY = ("dt", "query_step", "stage", "success")
_PER_EVENT = ("event_chunk", "event_step")


def _json_file(path: Path) -> Any:
    size = path.stat().st_size
    if size > MAX_JSON_BYTES:
        raise ValueError(f"{path}: {size} bytes, more than a trace's {MAX_JSON_BYTES}")
    try:
        return json.loads(path.read_bytes())
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: not JSON ({exc})") from exc


def _read_entry(path: Path, key: str, spec: Any) -> torch.Tensor:
    """One ``<key>.memmap`` of a trace folder, read (never mapped for writing) after its
    declared dtype and shape are checked against the allowlist, the size limit and the
    file's own size."""
    where = f"{path / 'meta.json'}: entry {key!r}"
    if not isinstance(spec, dict):
        raise ValueError(f"{where}: expected an object with dtype and shape, got {type(spec).__name__}")
    dtype = TRACE_DTYPES.get(spec.get("dtype"))
    if dtype is None:
        raise ValueError(f"{where}: dtype must be one of {sorted(TRACE_DTYPES)}, got {spec.get('dtype')!r}")
    shape = spec.get("shape")
    if (not isinstance(shape, list) or not 1 <= len(shape) <= 3
            or not all(isinstance(n, int) and not isinstance(n, bool) and 0 <= n <= 2**31 for n in shape)):
        raise ValueError(f"{where}: shape must be 1 to 3 non-negative integers, got {shape!r}")
    n_bytes = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
    if n_bytes > MAX_ENTRY_BYTES:
        raise ValueError(f"{where}: shape {shape} needs {n_bytes} bytes, more than a trace entry's {MAX_ENTRY_BYTES}")
    if n_bytes == 0:
        return torch.from_numpy(np.zeros(shape, dtype=dtype))
    file = path / f"{key}.memmap"
    if not file.is_file() or file.is_symlink():
        raise ValueError(f"{where}: {file.name} is missing (or not a plain file)")
    size = file.stat().st_size
    if size != n_bytes:
        raise ValueError(f"{where}: {file.name} has {size} bytes, shape {shape} of {spec['dtype']} needs {n_bytes} "
                         "(a truncated or altered trace)")
    with open(file, "rb") as f:
        array = np.frombuffer(f.read(), dtype=dtype).reshape(shape)
    return torch.from_numpy(array.copy())


def read_trace(run_dir: str | Path, seed: int, success: bool) -> Trace:
    """The trace of episode ``seed`` of a run folder, or ValueError saying what is missing
    or malformed. The folder is untrusted: it is only read (never mapped for writing, so a
    truncated file is never grown back), its JSON is plain data (TensorDict's ``_class`` and
    ``_type`` are not imported), and every entry's dtype, shape and size is checked before
    it is read, no pickle anywhere."""
    path = trace_path(run_dir, seed)
    if not has_trace(run_dir, seed):
        raise ValueError(f"run folder {run_dir} has no memory trace for seed {seed} (expected {path}); evaluate "
                         "with --record-memory to record one")
    meta = _json_file(path / "events.json")
    if not isinstance(meta, dict):
        raise ValueError(f"{path / 'events.json'}: expected a JSON object, got {type(meta).__name__}")
    names = meta.pop("names", None)
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise ValueError(f"{path / 'events.json'}: 'names' must be a list of event names (strings), got {names!r}")
    if not (path / "meta.json").is_file():
        raise ValueError(f"{path}: no meta.json (not a trace this tool wrote)")
    layout = _json_file(path / "meta.json")
    if not isinstance(layout, dict):
        raise ValueError(f"{path / 'meta.json'}: expected a JSON object, got {type(layout).__name__}")
    entries = {k: v for k, v in layout.items() if not k.startswith("_") and k not in ("shape", "device")}
    for key in entries:
        if not key.isidentifier():
            raise ValueError(f"{path / 'meta.json'}: entry name {key!r} is not an identifier")
    missing = [k for k in (*_PER_QUERY, *_PER_EVENT) if k not in entries]
    if missing:
        raise ValueError(f"{path / 'meta.json'}: missing entries {missing}")
    data = {k: _read_entry(path, k, v) for k, v in entries.items()}
    t = data["dt"].shape[0]
    for key, value in data.items():
        want = len(names) if key in _PER_EVENT else t
        if value.shape[0] != want or (key in (*_PER_QUERY, *_PER_EVENT) and value.dim() != 1):
            raise ValueError(f"{path / 'meta.json'}: entry {key!r} has shape {tuple(value.shape)}, expected "
                             f"({want}{', ...' if key not in (*_PER_QUERY, *_PER_EVENT) else ''}) "
                             f"({'one per event name' if key in _PER_EVENT else 'one per query'})")
    return Trace(int(seed), TensorDict(data, batch_size=[]), tuple(names), bool(success), meta)


def load_traces(run_dir: str | Path, successful_only: bool = False) -> list[Trace]:
    """The traces of a run folder's finished episodes, in seed order (ValueError when the
    folder holds no episode or an episode has no trace)."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise ValueError(f"{run_dir} is not a run folder (no such directory)")
    records = load_records(run_dir)
    if not records:
        raise ValueError(f"run folder {run_dir} holds no finished episode")
    missing = [s for s in sorted(records) if not has_trace(run_dir, s)]
    if missing:
        raise ValueError(f"run folder {run_dir} has no memory trace for {len(missing)} of its {len(records)} episodes "
                         f"(seeds {', '.join(map(str, missing[:3]))}{', ...' if len(missing) > 3 else ''}); evaluate "
                         "again with --record-memory (the finished episodes are re-run for their traces)")
    return [read_trace(run_dir, s, r["success"]) for s, r in sorted(records.items())
            if r["success"] or not successful_only]
