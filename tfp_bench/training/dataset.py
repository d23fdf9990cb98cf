"""Demonstration datasets: the scripted experts run through the shared executor (with the
schedule used for training) on the protocol's training seeds, stored as a TensorDict
memmap with one row per query.

Row fields (batch [N] = all queries of all episodes, in episode then query order):
  track observation keys (``proprio``, ``objects``, ``fixtures`` / ``front_rgb``, ...),
  ``dt`` (1,) seconds since the previous query (``H * control_dt`` at a first query),
  ``is_init`` (1,) first query of an episode, ``chunk`` (H, Da) the expert's full chunk
  (the training target), ``executed`` () how many of its rows were run, ``episode`` ()
  episode index, ``query`` () query index within it, ``instruction_id`` () index into
  ``meta.json["instructions"]``, and privileged ``stage`` / ``success`` at the query
  (analysis only, never a model input).
``meta.json`` beside it holds the env, track, executor settings, seeds, instructions and
the dataset's sha256 (over every field's bytes in key order).

Loading runs no code from the files, so a dataset from elsewhere is safe to load: every
row field is a tensor and everything else is JSON in ``meta.json``. ``load_dataset``
reads the tensors without pickle and refuses, with a ValueError, a folder that would need
it (a pickled entry, ``*.pickle``, which can run arbitrary code when loaded) or that holds
a field that is not a tensor.
"""

from __future__ import annotations

import hashlib
import json
import shutil
from collections.abc import Callable
import dataclasses
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDict

from tfp_bench.core.io import claim_output, write_json_atomic
from tfp_bench.core.seeds import train_seeds
from tfp_bench.harness.demo_noise import check_demo_noise
from tfp_bench.harness.executor import ExecutorConfig
from tfp_bench.harness.session import Session

_PICKLE_REFUSAL = ("refusing to load dataset {path}: it holds pickled data ({what}), and unpickling can "
                   "run arbitrary code; tfp-bench datasets hold tensors only and load without pickle "
                   "(re-create it with `tfp-bench collect`)")

ROW_KEYS_FIXED = ("dt", "is_init", "chunk", "executed", "episode", "query", "instruction_id", "stage", "success")


def dataset_hash(td: TensorDict) -> str:
    h = hashlib.sha256()
    for key in sorted(td.keys()):
        t = td.get(key).contiguous()
        h.update(key.encode())
        h.update(t.numpy().tobytes())
    return h.hexdigest()


def collect(env_id: str, episodes: int, out: str | Path, track: str = "state",
            executor: ExecutorConfig = ExecutorConfig(),
            on_episode: Callable[[int, dict[str, Any]], None] | None = None,
            schedules: tuple[str, ...] | None = None, replace: bool = False,
            inject_noise: float = 0.0) -> dict[str, Any]:
    """Collect ``episodes`` expert episodes into folder ``out``; returns its meta.
    ``schedules`` (default: ``executor``'s own): episode i runs under ``schedules[i % len]``
    with ``executor``'s other settings (``executor.demo_schedules("mixed")`` for a mix).
    ``inject_noise`` > 0: the executed actions are perturbed (DART,
    ``tfp_bench.harness.demo_noise``) while the recorded chunks stay the expert's clean
    ones at the states reached; the meta records it and the expert's success under it.
    ``out`` must be new, empty or (with ``replace``) a dataset (``claim_dataset``), checked
    before the first episode."""
    inject_noise = check_demo_noise(inject_noise)
    out = claim_dataset(out, replace)
    schedules = tuple(schedules or (executor.schedule,))
    sessions = [Session.build(env_id, track, "oracle", dataclasses.replace(executor, schedule=s),
                              demo_noise=inject_noise) for s in schedules]
    session = sessions[0]
    obs_keys = [k for k in session.policy.obs_keys if k != "instruction"]
    seeds = train_seeds(episodes)
    parts, instructions, outcomes = [], [], []
    for i, seed in enumerate(seeds):
        session = sessions[i % len(sessions)]
        record, roll = session.run_episode(seed)
        t = roll.batch_size[0]
        instr = str(session.chunked.unwrapped.instruction)
        if instr not in instructions:
            instructions.append(instr)
        row = TensorDict({k: roll.get(k) for k in obs_keys}, batch_size=[t])
        row.set("dt", roll.get("dt"))
        row.set("is_init", roll.get("is_init"))
        row.set("chunk", roll.get("action"))
        row.set("executed", roll.get(("next", "executed")))
        row.set("episode", torch.full((t,), i, dtype=torch.int64))
        row.set("query", torch.arange(t, dtype=torch.int64))
        row.set("instruction_id", torch.full((t,), instructions.index(instr), dtype=torch.int64))
        row.set("stage", roll.get("stage"))
        row.set("success", roll.get("success"))
        parts.append(row)
        outcomes.append(record)
        if on_episode is not None:
            on_episode(i, record)
    for sess in sessions:
        sess.close()
    return write_dataset(out, parts, replace=replace, meta={
        "env_id": env_id, "track": track, "executor": executor.to_dict(), "schedules": list(schedules),
        "control_dt": session.chunked.control_dt, "horizon": executor.horizon,
        "seeds": seeds, "episodes": len(seeds), "instructions": instructions, "obs_keys": obs_keys,
        **({"inject_noise": inject_noise} if inject_noise else {}),
        "expert_success": sum(o["success"] for o in outcomes)})


DATASET_ENTRIES = frozenset({"data", "meta.json"})


def is_dataset(path: str | Path) -> bool:
    """Whether folder ``path`` is a dataset this tool wrote (or the partial one a killed
    write left): nothing in it but ``data/`` and ``meta.json``, and a meta.json, if there
    is one, that is a JSON object with the dataset hash."""
    path = Path(path)
    if not path.is_dir() or path.is_symlink():
        return False
    names = {p.name for p in path.iterdir()}
    if not names <= DATASET_ENTRIES or ((path / "data").exists() and not (path / "data").is_dir()):
        return False
    if "meta.json" in names:
        try:
            meta = json.loads((path / "meta.json").read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError):
            return False
        return isinstance(meta, dict) and isinstance(meta.get("sha256"), str)
    return True


def claim_dataset(out: str | Path, replace: bool = False) -> Path:
    """``out`` as a dataset folder to write (``core.io.claim_output``), or ValueError."""
    return claim_output(out, "dataset", is_dataset, replace)


def write_dataset(out: str | Path, parts: list[TensorDict], meta: dict[str, Any],
                  replace: bool = False) -> dict[str, Any]:
    """Write the episodes' rows ``parts`` (each batch [T], the fields of the module
    docstring) and ``meta`` (plus ``queries`` and ``sha256``) to folder ``out``, which
    appears whole or not at all; returns the meta. An existing dataset at ``out`` is
    replaced only with ``replace``, and nothing else is ever deleted (``claim_dataset``;
    the ``.partial`` folder beside it is this tool's only when ``is_dataset`` says so)."""
    out = claim_dataset(out, replace)
    data = torch.cat(parts, dim=0)
    tmp = out.with_name(out.name + ".partial")
    if tmp.exists() or tmp.is_symlink():
        if not is_dataset(tmp):
            raise ValueError(f"{tmp} exists and is not a partial tfp-bench dataset; nothing was written "
                             "(move it away or choose another path)")
        shutil.rmtree(tmp)
    data.memmap_(str(tmp / "data"))
    meta = {**meta, "queries": int(data.batch_size[0]), "sha256": dataset_hash(data)}
    write_json_atomic(tmp / "meta.json", meta)
    if out.exists():
        shutil.rmtree(out)
    tmp.rename(out)
    return meta


def load_dataset(path: str | Path) -> tuple[TensorDict, dict[str, Any]]:
    """(rows, meta) of a collected dataset; ValueError naming the path when it is not one,
    or when loading it would need pickle (see the module docstring)."""
    path = Path(path)
    meta_path = path / "meta.json"
    if not meta_path.exists():
        raise ValueError(f"{path} is not a tfp-bench dataset (no meta.json); create one with `tfp-bench collect`")
    meta = json.loads(meta_path.read_text())
    data_dir = path / "data"
    if not data_dir.is_dir():
        raise ValueError(f"{path} is not a tfp-bench dataset (no data/ folder); create one with `tfp-bench collect`")
    pickled = sorted(p.relative_to(path).as_posix() for p in data_dir.rglob("*.pickle"))
    if pickled:
        raise ValueError(_PICKLE_REFUSAL.format(path=path, what=", ".join(pickled)))
    try:
        data = TensorDict.load_memmap(str(data_dir), allow_pickle=False)
    except RuntimeError as exc:  # pickled content the scan above did not see
        if "pickle" not in str(exc).lower():
            raise
        raise ValueError(_PICKLE_REFUSAL.format(path=path, what="a pickled entry")) from exc
    odd = sorted(k for k in data.keys() if not isinstance(data.get(k), torch.Tensor))
    if odd:
        raise ValueError(f"dataset {path} has field(s) {odd} that are not tensors; a tfp-bench dataset "
                         f"holds tensors only (anything else is JSON in meta.json)")
    return data, meta
