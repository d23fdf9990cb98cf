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


def read_trace(run_dir: str | Path, seed: int, success: bool) -> Trace:
    """The trace of episode ``seed`` of a run folder, or ValueError saying what is missing."""
    path = trace_path(run_dir, seed)
    if not has_trace(run_dir, seed):
        raise ValueError(f"run folder {run_dir} has no memory trace for seed {seed} (expected {path}); evaluate "
                         "with --record-memory to record one")
    meta = json.loads((path / "events.json").read_text())
    names = tuple(meta.pop("names"))
    data = TensorDict.load_memmap(str(path))
    return Trace(int(seed), data, names, bool(success), meta)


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
