"""LIBERO's recorded demonstrations (robomimic-layout HDF5, the files LIBERO publishes) as
tfp-bench datasets.

The layout read, as LIBERO writes it: a group ``data`` whose attribute ``problem_info``
is JSON with ``language_instruction`` (and ``bddl_file_name`` names the BDDL problem),
holding groups ``demo_0``, ``demo_1``, ... each with ``actions`` (T, 7) and ``states``
(T, D), the flattened MuJoCo state ``[time, qpos, qvel]`` before each action; ``rewards``
or ``dones`` (T,) when present say whether the recording succeeded.

Each demonstration is replayed in the suite's env from its first state (LIBERO's own
replay: no wait steps), so the observations are this env's, in the track asked for
(state or cameras), and the replay's success is checked against the recording's. Its
actions are cut into chunks of ``horizon`` executed whole (the executor's ``full``
schedule): a query every ``horizon`` steps, target chunk ``actions[t : t + horizon]``
(the last one padded with its final action, ``executed`` saying how many are real),
``dt = horizon * control_dt``. The recorded demos' start states are LIBERO's own, not the
protocol's test init states.
"""

from __future__ import annotations

import json
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict

from tfp_bench.envs import check_obs_mode, task_spec, track_env_kwargs
from tfp_bench.harness.executor import ExecutorConfig
from tfp_bench.training.dataset import claim_dataset, write_dataset


def _demo_index(name: str) -> int:
    m = re.fullmatch(r"demo_(\d+)", name)
    return int(m.group(1)) if m else -1


def _task_of(env, env_id: str, attrs: Any, path: Path) -> int:
    """The suite task a file's demonstrations are of, from its instruction or BDDL name."""
    text, bddl = "", ""
    if "problem_info" in attrs:
        try:
            text = str(json.loads(attrs["problem_info"]).get("language_instruction", ""))
        except (ValueError, TypeError, AttributeError) as exc:
            raise ValueError(f"{path}: data.attrs['problem_info'] is not JSON with language_instruction: {exc}") from exc
    if "bddl_file_name" in attrs:
        bddl = Path(str(attrs["bddl_file_name"])).name

    def norm(t: str) -> str:
        return " ".join(re.findall(r"[a-z0-9]+", t.lower()))

    for task in env.tasks:
        if (bddl and Path(task.bddl_file).name == bddl) or (text and norm(task.language) == norm(text)):
            return task.task_id
    raise ValueError(f"{path}: its demonstrations (instruction {text!r}, BDDL {bddl!r}) are of no task of "
                     f"{env_id}; its tasks: " + "; ".join(t.language for t in env.tasks))


#: bounds of a demonstration file: steps per demo, state width, demos per file
MAX_STEPS = 100_000
MAX_STATE_DIM = 4096
MAX_DEMOS = 10_000


def _array(path: Path, where: str, ds: Any, columns: int | None, what: str) -> np.ndarray:
    """One dataset of a demo, read only after its declaration is checked: stored in this
    file (no external or virtual storage), a real numeric dtype, the expected rank, and a
    size within the bounds (so a small file declaring a huge dataset is refused before
    anything is allocated)."""
    import h5py

    if not isinstance(ds, h5py.Dataset):
        raise ValueError(f"{path}: {where} is a {type(ds).__name__}, expected a dataset of {what}")
    if ds.external or ds.is_virtual:
        raise ValueError(f"{path}: {where} keeps its data outside this file (external or virtual storage); "
                         "refusing to read other files")
    if ds.dtype.kind not in "fiu" or ds.dtype.fields is not None:
        raise ValueError(f"{path}: {where} has dtype {ds.dtype}, expected real numbers ({what})")
    shape = ds.shape
    rank = 1 if columns is None else 2
    if shape is None or len(shape) != rank:
        raise ValueError(f"{path}: {where} has shape {shape}, expected {what}")
    if not 1 <= shape[0] <= MAX_STEPS:
        raise ValueError(f"{path}: {where} has {shape[0]} rows, expected 1 to {MAX_STEPS} ({what})")
    if rank == 2 and not (shape[1] == columns if columns else 1 <= shape[1] <= MAX_STATE_DIM):
        raise ValueError(f"{path}: {where} has shape {shape}, expected {what}")
    return np.asarray(ds[()], np.float64)


def read_demos(path: str | Path) -> tuple[Any, list[tuple[str, np.ndarray, np.ndarray, bool | None]]]:
    """(``data`` attributes, [(name, actions (T, 7), states (T, D), recorded success or
    None)]) of one file, in demo order; ValueError naming the file and the field that is
    missing or malformed. The file is untrusted: every dataset's declaration is checked
    before it is read (``_array``), and links to other files are not followed."""
    import h5py

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such file (expected a LIBERO demonstration HDF5 file)")
    try:
        h = h5py.File(path, "r")
    except OSError as exc:
        raise ValueError(f"{path}: not an HDF5 file ({exc})") from exc
    with h:
        if "data" not in h or not isinstance(h.get("data", getlink=True), h5py.HardLink):
            raise ValueError(f"{path}: no 'data' group; expected LIBERO's robomimic layout data/demo_N/{{actions,states}}")
        data = h["data"]
        if not isinstance(data, h5py.Group):
            raise ValueError(f"{path}: 'data' is not a group")
        names = sorted((k for k in data if _demo_index(k) >= 0), key=_demo_index)
        if not names:
            raise ValueError(f"{path}: 'data' holds no demo_N groups (it has {sorted(data)[:5]})")
        if len(names) > MAX_DEMOS:
            raise ValueError(f"{path}: {len(names)} demos, at most {MAX_DEMOS} per file")
        demos = []
        for name in names:
            link = data.get(name, getlink=True)
            if not isinstance(link, h5py.HardLink):
                raise ValueError(f"{path}: data/{name} is a {type(link).__name__}; links are not followed")
            g = data[name]
            if not isinstance(g, h5py.Group):
                raise ValueError(f"{path}: data/{name} is not a group of actions and states")
            missing = [k for k in ("actions", "states") if k not in g]
            if missing:
                raise ValueError(f"{path}: data/{name} lacks {missing}")
            for k in g:
                if not isinstance(g.get(k, getlink=True), h5py.HardLink):
                    raise ValueError(f"{path}: data/{name}/{k} is a link; links are not followed")
            actions = _array(path, f"data/{name}/actions", g["actions"], 7, "actions (T, 7)")
            states = _array(path, f"data/{name}/states", g["states"], 0, "states (T, D)")
            if len(states) != len(actions):
                raise ValueError(f"{path}: data/{name}: expected actions (T, 7) and states (T, D), got "
                                 f"{actions.shape} and {states.shape}")
            if not (np.isfinite(actions).all() and np.isfinite(states).all()):
                raise ValueError(f"{path}: data/{name}: actions or states hold NaN or inf")
            recorded = None
            for key in ("dones", "rewards"):
                if key in g:
                    flags = _array(path, f"data/{name}/{key}", g[key], None, f"{key} (T,)")
                    recorded = bool(flags[-1] > 0)
                    break
            demos.append((name, actions, states, recorded))
        return dict(data.attrs), demos


def convert_hdf5(files: Sequence[str | Path], env_id: str, out: str | Path, track: str = "state",
                 horizon: int = ExecutorConfig().horizon, replace: bool = False) -> dict[str, Any]:
    """Convert LIBERO demonstration files of suite ``env_id`` into a dataset folder ``out``
    (see the module docstring; an existing one only with ``replace``); returns its meta,
    with ``replay_success`` and, per demonstration, whether the replay agreed with the
    recording."""
    import gymnasium as gym

    claim_dataset(out, replace)
    check_obs_mode(env_id, track)
    if task_spec(env_id).simulator != "libero":
        raise ValueError(f"--from-hdf5 converts LIBERO demonstrations: the env must be a TFP/LIBERO-* id, got {env_id!r}")
    if horizon < 1:
        raise ValueError(f"horizon must be >= 1, got {horizon}")
    read = [(Path(f), *read_demos(f)) for f in files]   # every file checked before any replay
    env = gym.make(env_id, obs_mode=track, **track_env_kwargs(env_id, track)).unwrapped
    control_dt = env.config.control_dt
    parts, instructions, sources = [], [], []
    try:
        for path, attrs, demos in read:
            task_id = _task_of(env, env_id, attrs, path)
            instr = env.tasks[task_id].language
            if instr not in instructions:
                instructions.append(instr)
            for name, actions, states, recorded in demos:
                rows, replayed = _replay(env, task_id, actions, states, horizon, control_dt, len(sources),
                                         instructions.index(instr))
                parts.append(rows)
                sources.append({"file": path.name, "demo": name, "task_id": task_id, "steps": len(actions),
                                "recorded_success": recorded, "replay_success": replayed})
    finally:
        env.close()
    obs_keys = sorted(k for k in parts[0].keys() if k not in _ROW_KEYS)
    return write_dataset(out, parts, replace=replace, meta={
        "env_id": env_id, "track": track,
        "executor": ExecutorConfig(schedule="full", horizon=horizon).to_dict(), "schedules": ["full"],
        "control_dt": control_dt, "horizon": horizon, "seeds": [], "episodes": len(sources),
        "instructions": instructions, "obs_keys": obs_keys,
        "expert_success": sum(s["replay_success"] for s in sources),
        "source": {"format": "LIBERO robomimic HDF5", "demos": sources}})


_ROW_KEYS = {"dt", "is_init", "chunk", "executed", "episode", "query", "instruction_id", "stage", "success"}


def _replay(env, task_id: int, actions: np.ndarray, states: np.ndarray, horizon: int, control_dt: float,
            episode: int, instruction_id: int) -> tuple[TensorDict, bool]:
    """One demonstration replayed from its first state: its query rows (batch [Q]) and
    whether the replay succeeded at some step."""
    obs, info = env.reset_to_state(task_id, states[0])
    low, high = env.action_space.low, env.action_space.high
    acts = np.clip(actions, low, high)
    rows: dict[str, list] = {}
    ever = False
    for t in range(len(acts)):
        if t % horizon == 0:
            chunk = acts[t:t + horizon]
            executed = len(chunk)
            chunk = np.concatenate([chunk, np.repeat(chunk[-1:], horizon - executed, 0)])
            for k, v in obs.items():
                if k != "instruction":
                    rows.setdefault(k, []).append(np.asarray(v))
            rows.setdefault("chunk", []).append(chunk.astype(np.float32))
            rows.setdefault("executed", []).append(executed)
            rows.setdefault("stage", []).append(int(info["stage"]))
            rows.setdefault("success", []).append(bool(info["success"]))
        obs, _, _, _, info = env.step(acts[t])
        ever = ever or bool(info["success"])
    q = len(rows["chunk"])
    td = TensorDict({k: torch.as_tensor(np.stack(v)) for k, v in rows.items()
                     if k not in ("executed", "stage", "success")}, batch_size=[q])
    td.set("executed", torch.as_tensor(rows["executed"], dtype=torch.int64))
    td.set("stage", torch.as_tensor(rows["stage"], dtype=torch.int64))
    td.set("success", torch.as_tensor(rows["success"], dtype=torch.bool))
    td.set("dt", torch.full((q, 1), horizon * control_dt, dtype=torch.float32))
    is_init = torch.zeros((q, 1), dtype=torch.bool)
    is_init[0] = True
    td.set("is_init", is_init)
    td.set("episode", torch.full((q,), episode, dtype=torch.int64))
    td.set("query", torch.arange(q, dtype=torch.int64))
    td.set("instruction_id", torch.full((q,), instruction_id, dtype=torch.int64))
    return td, ever
