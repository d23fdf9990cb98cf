"""Shared fixtures: expert rollouts are expensive, so each episode is run once per test run
(a file cache shared by the pytest-xdist workers, see ``RolloutCache``); and the
parametrisation over every registered task, with its simulator's marker.

A simulator that cannot run here (ManiSkill without its package or a Vulkan device) makes
its tests skip with the reason, unless TFP_REQUIRE_SIMULATORS=1 (set by .ci/run), under
which they fail instead.
"""

from __future__ import annotations

import json
import os
from functools import cache
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import tfp_bench  # noqa: F401
from tfp_bench.envs import SIMULATORS, TASKS, expert_rng, make_expert
from tfp_bench.analysis.tells import state_vector

#: the scripted experts' episodes of the tests, each rolled out once per run and shared by
#: every test that reads them (``expert_runs``): held-out seeds (neither training nor test
#: seeds), 100 in each A1 task's default control mode, the first 25 of them in the other
EXPERT_SEEDS = list(range(5000, 5100))
OTHER_MODE_SEEDS = EXPERT_SEEDS[:25]


@cache
def simulator_ready(simulator: str) -> tuple[bool, str]:
    """Whether a simulator's envs can be made here, and why not (its ``SimulatorSpec`` row's
    readiness check)."""
    if simulator not in SIMULATORS:
        return False, f"unknown simulator {simulator!r}; the rows of SIMULATORS: {', '.join(SIMULATORS)}"
    return SIMULATORS[simulator].ready()


def require_simulator(simulator: str) -> None:
    """Skip (or, under TFP_REQUIRE_SIMULATORS=1, fail) when the simulator cannot run here."""
    ready, why = simulator_ready(simulator)
    if not ready:
        if os.environ.get("TFP_REQUIRE_SIMULATORS") == "1":
            pytest.fail(f"TFP_REQUIRE_SIMULATORS=1 but {simulator} cannot run here: {why}")
        pytest.skip(f"{simulator} unavailable: {why}")


def task_params(modes: bool = False) -> list:
    """Every registered id (or (id, obs_mode) pair) as a pytest param with its simulator's marker."""
    out = []
    for spec in TASKS.values():
        marks = [getattr(pytest.mark, spec.simulator)]
        for mode in (spec.obs_modes if modes else (None,)):
            args = (spec.id, mode) if modes else (spec.id,)
            out.append(pytest.param(*args, marks=marks, id="-".join(a for a in args if a)))
    return out


#: the simulators whose scenes take seconds to build (a ManiSkill or LIBERO reset is 10-30 s
#: on a CPU): every test of theirs is in the slow tier, so ``-m "not slow"`` stays quick
SLOW_SIMULATORS = ("maniskill", "libero")


def pytest_collection_modifyitems(config, items):
    for item in items:
        if any(item.get_closest_marker(sim) is not None for sim in SLOW_SIMULATORS):
            item.add_marker(pytest.mark.slow)


@pytest.fixture(autouse=True)
def _simulator_available(request):
    for sim in SIMULATORS:
        if request.node.get_closest_marker(sim) is not None:
            require_simulator(sim)


# class attributes that change an A1 env's default control mode or its observation, not its
# episodes: a subclass that sets only these replays its parent's episodes
OBSERVATION_ONLY_ATTRS = {"default_control_mode", "observe_tcp"}


def expert_cases() -> list:
    """(env_id, control_mode) of every A1 task in each control mode, as pytest params, once
    per distinct env: 8 cases today (ObjectSwap-v0, -v1, CountingPickPlace-v0 and
    OccludedIntercept-v0, each in joint_pos and ee_delta). An id whose class only changes an
    earlier id's default control mode and what it observes (``CountingPickPlaceV1Env``: its
    ``default_control_mode`` and ``observe_tcp``, which adds ``tcp_pose``/``tcp_command`` to
    the observation but moves nothing) runs the same episodes in each mode, so it is left
    out (``tests/test_ee_control.py`` checks that those episodes are the same, and
    ``tests/test_experts.py`` that it is left out and nothing else is)."""
    from tfp_bench.envs.a1.ee_control import CONTROL_MODES

    out, seen = [], set()
    for spec in TASKS.values():
        if spec.simulator != "mujoco":
            continue
        cls = spec.env_class()
        own = {k for k in vars(cls) if not k.startswith("__")} - OBSERVATION_ONLY_ATTRS
        behaviour = cls.__mro__[1] if not own else cls
        for mode in CONTROL_MODES:
            key = (behaviour, spec.expert, mode)
            if key not in seen:
                seen.add(key)
                out.append(pytest.param(spec.id, mode, marks=[pytest.mark.mujoco], id=f"{spec.id}-{mode}"))
    return out


def rollout_expert(env_id: str, seed: int, obs_mode: str = "state", control_mode: str | None = None):
    """(first obs, last obs, last info) of one expert episode; added to the info:
    ``first_success_step`` (the first step from which success held to the end, None if it
    never did) and ``grasp_states`` (``tells.state_vector`` of the observation at each step
    a grasp event fired, the mid-episode states of ``tests/test_tells.py``).
    ``control_mode`` None: the task's default."""
    env = gym.make(env_id, obs_mode=obs_mode, **({} if control_mode is None else {"control_mode": control_mode}))
    first, _ = env.reset(seed=seed)
    expert = make_expert(env_id, expert_rng(seed))
    expert.reset(env)
    since, grasps = None, []
    while True:
        obs, _, term, trunc, info = env.step(expert.act(env))
        since = (since if since is not None else info["elapsed_steps"]) if info["success"] else None
        if any(str(e).startswith("grasp:") for e in info.get("events", ())):
            grasps.append(state_vector(obs)[0])
        if term or trunc:
            env.close()
            info["first_success_step"] = since
            info["grasp_states"] = grasps
            return first, obs, info


def _jsonable(v):
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, np.generic):
        return v.item()
    return v


class RolloutCache:
    """Expert episodes (``rollout_expert``'s (first obs, last obs, last info)) in files under
    ``root``, one ``.npz`` per (env_id, control_mode, seed): the observations' arrays, and
    the observations' strings and the info as JSON (no pickle). Shared by processes: each
    episode file is written by the one process that holds its lock (``filelock``), then
    renamed into place. A process that needs episodes first takes those nobody is rolling
    out (so two workers that need the same set split it), then waits for the others'.
    Info values come back as JSON gives them (arrays as lists)."""

    def __init__(self, root: Path):
        self.root = Path(root)
        self.root.mkdir(parents=True, exist_ok=True)
        self._memo: dict[tuple, tuple] = {}
        self.rolled_out = 0  # episodes this process computed (the rest were read)

    def _path(self, env_id: str, control_mode: str | None, seed: int) -> Path:
        return self.root / f"{env_id.replace('/', '_')}__{control_mode or 'default'}__{seed}.npz"

    def _load(self, path: Path):
        if not path.exists():
            return None
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            obs = []
            for part in ("first", "last"):
                o = {k[len(part) + 1:]: z[k] for k in z.files if k.startswith(part + "/")}
                o.update(meta[part])
                obs.append(o)
        return obs[0], obs[1], meta["info"]

    def _store(self, path: Path, episode) -> None:
        first, last, info = episode
        arrays, meta = {}, {"info": _jsonable(info)}
        for part, o in (("first", first), ("last", last)):
            meta[part] = {}
            for k, v in o.items():
                if isinstance(v, np.ndarray):
                    arrays[f"{part}/{k}"] = v
                else:
                    meta[part][k] = _jsonable(v)
        tmp = path.with_name(path.name + f".{os.getpid()}.tmp")
        with open(tmp, "wb") as f:
            np.savez(f, meta=np.array(json.dumps(meta)), **arrays)
        os.replace(tmp, path)

    def _get(self, env_id, control_mode, seed, wait: bool):
        """The episode, rolled out here if nobody has; None if another process holds its
        lock and ``wait`` is False."""
        from filelock import FileLock, Timeout

        path = self._path(env_id, control_mode, seed)
        episode = self._load(path)
        if episode is not None:
            return episode
        lock = FileLock(str(path) + ".lock")
        try:
            lock.acquire(timeout=-1 if wait else 0)
        except Timeout:
            return None
        try:
            episode = self._load(path)  # written while we waited
            if episode is None:
                self._store(path, rollout_expert(env_id, seed, control_mode=control_mode))
                self.rolled_out += 1
                episode = self._load(path)  # what every process reads: the same types
            return episode
        finally:
            lock.release()

    def episodes(self, env_id: str, control_mode: str | None, seeds) -> list:
        key = (env_id, control_mode, tuple(seeds))
        if key not in self._memo:
            got = {s: self._get(env_id, control_mode, s, wait=False) for s in key[2]}
            for s in key[2]:
                if got[s] is None:
                    got[s] = self._get(env_id, control_mode, s, wait=True)
            self._memo[key] = tuple(got[s] for s in key[2])
        return list(self._memo[key])


@pytest.fixture(scope="session")
def rollout_cache(tmp_path_factory) -> RolloutCache:
    """One cache per test run: under pytest-xdist in the workers' shared temp root."""
    base = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        base = base.parent
    return RolloutCache(base / "expert-rollouts")


def default_control_mode(env_id: str) -> str:
    """The control mode an A1 task runs in when none is given."""
    return TASKS[env_id].env_class().default_control_mode


@pytest.fixture(scope="session")
def expert_runs(rollout_cache):
    """``get(env_id, control_mode=None, seeds=None)``: the expert's episodes on ``seeds``
    (default: ``EXPERT_SEEDS`` in the task's default control mode, ``OTHER_MODE_SEEDS`` in
    the other), each rolled out once per test run. ``control_mode`` None is the task's
    default, so a test that names it and one that does not share the episodes."""

    def get(env_id: str, control_mode: str | None = None, seeds=None):
        default = default_control_mode(env_id)
        mode = control_mode or default
        if seeds is None:
            seeds = EXPERT_SEEDS if mode == default else OTHER_MODE_SEEDS
        return rollout_cache.episodes(env_id, mode, seeds)

    return get


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(0)
