"""The shared irregular-query executor: runs a prefix of each action chunk, re-queries,
and reports the elapsed interval ``dt`` to the agent's memory.

Chunk indexing (one convention, used everywhere): a chunk is an array (H, Da); row j is
the action for the j-th control step after the query; the executor runs rows 0..E-1 and
then re-queries, so the next query sees ``dt = E * control_dt``.

Schedules (``ExecutorConfig.schedule``):
  - ``full``: E = H.
  - ``adaptive``: the paper's rule. Per-step risk R_j = l_j J_j + l_b B_j + l_c C_j with
    J_j the action jerk (largest |third difference| over the arm joints, over the
    sequence previous-executed-action + chunk), B_j = 1 where the gripper command crosses
    ``gripper_threshold`` between steps j-1 and j, C_j the jump from the previously
    executed action (j = 0 only). Run the full horizon unless the chunk crosses a gripper
    transition (then E = j + 1: execute the transition, re-query to see its outcome) or a
    sustained high-risk region (R above ``risk_threshold`` for ``sustain`` consecutive
    steps from j0: then E = j0, re-plan before it); E is clipped to [E_min, H].
  - ``random``: E uniform in [E_min, H] from the episode's seed.
  - ``jitter``: adaptive E plus a seeded uniform offset in [-jitter, +jitter], clipped.

The first query of an episode has no previous one: it gets ``dt = H * control_dt`` (the
nominal full-chunk interval) and ``is_init = True``; agents reset their memory on
``is_init``, so this dt is only ever combined with a zero belief.

This is a Gymnasium wrapper that steps a whole chunk, rather than TorchRL's
``MultiStepActorWrapper``: it needs per-step access to the env (an episode ending inside a
prefix, summed reward, executed actions), it makes one TorchRL transition equal one policy
query (the unit EATB trains on), and it wraps any Gymnasium env, ManiSkill's included.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from tfp_bench.core.schedules import DEMO_SCHEDULES, SCHEDULES, demo_schedules  # noqa: F401  (named from here too)
from tfp_bench.core.seeds import EXECUTOR_STREAM, stream


@dataclass(frozen=True)
class ExecutorConfig:
    """Executor settings (defaults are the benchmark's protocol).

    Attributes:
        schedule: one of ``SCHEDULES``.
        horizon: H, actions per chunk.
        e_min: E_min, the fewest actions executed per query (1 <= E_min <= H).
        jerk_weight: l_j.
        boundary_weight: l_b.
        continuity_weight: l_c.
        risk_threshold: R above this is high risk.
        sustain: consecutive high-risk steps that make a sustained region.
        gripper_threshold: gripper command level whose crossing is a transition.
        gripper_index: index of the gripper command in an action (-1: the last entry,
            which is where every tfp-bench env puts it).
        arm_dims: number of leading action dims (arm commands) used for jerk/continuity;
            ``None``: every dim before the gripper (6 on the A1 tasks, 3 on ShellGameTouch).
        jitter: largest offset of the ``jitter`` schedule.
    """

    schedule: str = "adaptive"
    horizon: int = 10
    e_min: int = 3
    jerk_weight: float = 1.0
    boundary_weight: float = 1.0
    continuity_weight: float = 1.0
    risk_threshold: float = 0.05
    sustain: int = 2
    gripper_threshold: float = 0.5
    gripper_index: int = -1
    arm_dims: int | None = None
    jitter: int = 3

    def __post_init__(self) -> None:
        if self.schedule not in SCHEDULES:
            raise ValueError(f"unknown schedule {self.schedule!r}; valid schedules: {', '.join(SCHEDULES)}")
        if self.horizon < 1:
            raise ValueError(f"ExecutorConfig.horizon must be >= 1, got {self.horizon}")
        if not 1 <= self.e_min <= self.horizon:
            raise ValueError(f"ExecutorConfig.e_min must be in [1, horizon={self.horizon}], got {self.e_min}")
        if self.sustain < 1:
            raise ValueError(f"ExecutorConfig.sustain must be >= 1, got {self.sustain}")
        if self.jitter < 0:
            raise ValueError(f"ExecutorConfig.jitter must be >= 0, got {self.jitter}")
        for name in ("jerk_weight", "boundary_weight", "continuity_weight", "risk_threshold"):
            if getattr(self, name) < 0:
                raise ValueError(f"ExecutorConfig.{name} must be >= 0, got {getattr(self, name)}")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def risk_profile(chunk: np.ndarray, prev_action: np.ndarray | None,
                 cfg: ExecutorConfig) -> tuple[np.ndarray, np.ndarray]:
    """Per-step risk R (H,) and gripper-transition indicator B (H,) of a chunk (H, Da)."""
    h = len(chunk)
    n_arm = chunk.shape[1] - 1 if cfg.arm_dims is None else cfg.arm_dims
    arm = chunk[:, :n_arm].astype(np.float64)
    grip = chunk[:, cfg.gripper_index].astype(np.float64)
    if prev_action is not None:
        seq = np.concatenate([prev_action[None, :n_arm], arm])
        prev_grip = np.concatenate([[prev_action[cfg.gripper_index]], grip])
    else:
        seq, prev_grip = arm, np.concatenate([[grip[0]], grip])
    offset = len(seq) - h
    jerk = np.zeros(h)
    if len(seq) >= 4:
        d3 = np.abs(np.diff(seq, n=3, axis=0)).max(axis=1)  # d3[i] ends at seq index i + 3
        first = max(0, 3 - offset)  # chunk steps with three predecessors in seq
        jerk[first:] = d3[first + offset - 3:]
    above = prev_grip >= cfg.gripper_threshold
    boundary = (above[1:] != above[:-1]).astype(np.float64)
    cont = np.zeros(h)
    if prev_action is not None:
        cont[0] = np.abs(arm[0] - prev_action[:n_arm]).max()
    risk = cfg.jerk_weight * jerk + cfg.boundary_weight * boundary + cfg.continuity_weight * cont
    return risk, boundary


def adaptive_prefix(chunk: np.ndarray, prev_action: np.ndarray | None, cfg: ExecutorConfig) -> int:
    """E of the adaptive rule for one chunk (see module doc)."""
    risk, boundary = risk_profile(chunk, prev_action, cfg)
    h = len(chunk)
    e = h
    hits = np.flatnonzero(boundary > 0)
    if len(hits):
        e = min(e, int(hits[0]) + 1)
    high = risk > cfg.risk_threshold
    run = 0
    for j in range(h):
        run = run + 1 if high[j] else 0
        if run >= cfg.sustain:
            e = min(e, j - cfg.sustain + 1)
            break
    return int(np.clip(e, cfg.e_min, h))


def choose_prefix(chunk: np.ndarray, prev_action: np.ndarray | None, cfg: ExecutorConfig,
                  rng: np.random.Generator) -> int:
    """E_t for one chunk under ``cfg.schedule``."""
    if cfg.schedule == "full":
        return cfg.horizon
    if cfg.schedule == "random":
        return int(rng.integers(cfg.e_min, cfg.horizon + 1))
    e = adaptive_prefix(chunk, prev_action, cfg)
    if cfg.schedule == "jitter":
        e = int(np.clip(e + rng.integers(-cfg.jitter, cfg.jitter + 1), cfg.e_min, cfg.horizon))
    return e


def schedule_stats(dts: list[float]) -> dict[str, float]:
    """Summary of an episode's query intervals: count, mean, std and coefficient of
    variation (std / mean) of dt, the schedule's irregularity."""
    a = np.asarray(dts, dtype=np.float64)
    if len(a) == 0:
        return {"queries": 0, "dt_mean": 0.0, "dt_std": 0.0, "dt_cv": 0.0}
    mean = float(a.mean())
    std = float(a.std())
    return {"queries": int(len(a)), "dt_mean": mean, "dt_std": std, "dt_cv": std / mean if mean > 0 else 0.0}


def check_chunk(chunk: Any, horizon: int, action_dim: int, source: str = "action chunk",
                error: type[ValueError] = ValueError) -> np.ndarray:
    """``chunk`` as a real-valued (H, Da) array with finite entries, or ``error`` saying
    what came instead (``source`` names who produced it, e.g. an agent). The one check of
    a chunk: the executor runs it on every step, the harness on every agent's output.

    Example:
        >>> check_chunk([[0.0, 1.0]] * 3, 3, 2).shape
        (3, 2)
        >>> check_chunk(np.zeros((2, 2)), 3, 2)
        Traceback (most recent call last):
        ...
        ValueError: action chunk must have shape (H, Da) = (3, 2), got (2, 2)
    """
    want = (horizon, action_dim)
    try:
        arr = np.asarray(chunk)
    except (TypeError, ValueError) as exc:  # ragged lists, objects that are not array-like
        raise error(f"{source} must be a numeric array of shape (H, Da) = {want}: {exc}") from exc
    if arr.dtype.kind not in "fiu":
        raise error(f"{source} must be a real-valued array of shape (H, Da) = {want}, got dtype {arr.dtype}")
    if arr.shape != want:
        raise error(f"{source} must have shape (H, Da) = {want}, got {arr.shape}")
    if not np.isfinite(arr).all():
        rows = sorted(set(np.argwhere(~np.isfinite(arr))[:, 0].tolist()))
        raise error(f"{source} contains NaN or inf in rows {rows}")
    return arr


class ChunkExecutor(gym.Wrapper):
    """Steps a whole action chunk (H, Da) per ``step`` through a prefix schedule.

    Observation: the wrapped env's dict plus ``dt`` (1,) float32, the seconds elapsed
    since the previous query (``H * control_dt`` at the first query).
    ``step(chunk)`` returns the observation at the re-query, the reward summed over the
    executed prefix, terminated/truncated of the last executed step, and the last step's
    info plus ``executed`` (E actually run; shorter than planned when the episode ended),
    ``planned`` (E chosen), ``dt`` and ``executed_actions`` (E, Da).
    ``episode_schedule`` holds (E, dt) of every query so far; ``episode_events`` the
    env's privileged events so far as (query, step, name): the query whose chunk was
    running, the control step of the episode (0-based) and the event's name, from the
    env's ``info["events"]`` at each step (names, or flags over ``event_names`` in the
    numeric info form) or, for an env without events, ``"stage N"`` whenever
    ``info["stage"]`` changes to N. They are for analysis only; agents never see them.

    Example:
        >>> import gymnasium as gym, numpy as np, tfp_bench
        >>> env = ChunkExecutor(gym.make("TFP/ObjectSwap-v0"), ExecutorConfig(schedule="full"))
        >>> obs, info = env.reset(seed=0)
        >>> chunk = np.tile(np.concatenate([env.unwrapped.home_qpos, [0.0]]), (10, 1))
        >>> obs, r, term, trunc, info = env.step(chunk)
        >>> int(info["executed"]), round(float(obs["dt"][0]), 3)
        (10, 0.5)
    """

    #: privileged scalar info entries passed on as numpy scalars (for TorchRL's info
    #: reader, which needs arrays); they stay in ``info``, never in the observation.
    numeric_info_keys: tuple[str, ...] = ("success", "stage")

    def __init__(self, env: gym.Env, config: ExecutorConfig = ExecutorConfig(),
                 control_dt: float | None = None) -> None:
        super().__init__(env)
        if not isinstance(env.action_space, spaces.Box) or len(env.action_space.shape) != 1:
            raise ValueError(f"ChunkExecutor needs a 1-D Box action space, got {env.action_space}")
        if not isinstance(env.observation_space, spaces.Dict):
            raise ValueError(f"ChunkExecutor needs a Dict observation space, got {type(env.observation_space).__name__}")
        self.config = config
        self.control_dt = float(control_dt if control_dt is not None else env.unwrapped.config.control_dt)
        inner = env.action_space
        self.action_dim = inner.shape[0]
        h = config.horizon
        self.action_space = spaces.Box(np.tile(inner.low, (h, 1)), np.tile(inner.high, (h, 1)),
                                       dtype=inner.dtype)
        self.observation_space = spaces.Dict(
            {**env.observation_space.spaces, "dt": spaces.Box(0.0, np.inf, shape=(1,), dtype=np.float32)})
        self._rng = np.random.default_rng(0)
        self._prev: np.ndarray | None = None
        self.episode_schedule: list[tuple[int, float]] = []
        self.episode_events: list[tuple[int, int, str]] = []
        self._steps, self._stage = 0, None
        self._filming = False
        self.frames: list[np.ndarray] = []
        self.reset_info: dict[str, Any] = {}

    def film(self, on: bool) -> None:
        """From the next reset on, keep ``env.render()`` of the start and of every control
        step in ``frames`` (``on``), or keep none. The env needs ``render_mode="rgb_array"``."""
        if on and getattr(self.env, "render_mode", None) != "rgb_array":
            raise ValueError(f"filming needs an env made with render_mode='rgb_array', this one has "
                             f"{getattr(self.env, 'render_mode', None)!r}")
        self._filming = bool(on)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        ss = stream(seed, EXECUTOR_STREAM) if seed is not None else None
        self._rng = np.random.default_rng(ss)
        self._prev = None
        self.episode_schedule = []
        self.episode_events = []
        self._steps, self._stage = 0, info.get("stage")
        self.frames = [np.asarray(self.env.render())] if self._filming else []
        info = self._numeric(info)
        self.last_info = self.reset_info = info
        obs = dict(obs)
        obs["dt"] = np.array([self.config.horizon * self.control_dt], dtype=np.float32)
        return obs, info

    def _numeric(self, info: dict[str, Any]) -> dict[str, Any]:
        info = dict(info)
        for key in self.numeric_info_keys:
            if key in info and isinstance(info[key], (bool, int, float, np.generic)):
                info[key] = np.asarray(info[key])
        return info

    def validate_chunk(self, chunk: Any) -> np.ndarray:
        """``chunk`` as an (H, Da) array of the env's action dtype, or ValueError (see
        :func:`check_chunk`): a script's float64 chunk and a torch policy's float32 one
        step any wrapped env alike, and the adaptive prefix is chosen on what is executed."""
        chunk = check_chunk(chunk, self.config.horizon, self.action_dim)
        dtype = getattr(self.env.action_space, "dtype", None)
        return chunk.astype(dtype, copy=False) if dtype is not None and dtype.kind == "f" else chunk

    def step(self, chunk):
        chunk = self.validate_chunk(chunk)
        e = choose_prefix(chunk, self._prev, self.config, self._rng)
        total = 0.0
        executed = []
        obs = info = None
        terminated = truncated = False
        for j in range(e):
            obs, reward, terminated, truncated, info = self.env.step(chunk[j])
            self._note_events(info)
            if self._filming:
                self.frames.append(np.asarray(self.env.render()))
            total += float(reward)
            executed.append(chunk[j])
            if terminated or truncated:
                break
        n = len(executed)
        self._prev = np.asarray(executed[-1], dtype=np.float64)
        dt = n * self.control_dt
        self.episode_schedule.append((n, dt))
        obs = dict(obs)
        obs["dt"] = np.array([dt], dtype=np.float32)
        info = self._numeric(info)
        # numpy scalars so TorchRL's info reader can carry them into the TensorDict
        info.update(executed=np.int64(n), planned=np.int64(e), dt=np.float32(dt),
                    executed_actions=np.stack(executed))
        self.last_info = info
        return obs, total, terminated, truncated, info

    def _note_events(self, info: dict[str, Any]) -> None:
        """Add the events of the step just taken to ``episode_events``."""
        query, step = len(self.episode_schedule), self._steps
        self._steps += 1
        if "events" in info:
            events = info["events"]
            if isinstance(events, np.ndarray) and events.dtype == bool:  # the numeric info form
                names = getattr(self.env.unwrapped, "event_names", ())
                events = [n for n, flag in zip(names, events.tolist()) if flag]
            self.episode_events.extend((query, step, str(name)) for name in events)
            return
        stage = info.get("stage")
        if stage is not None and self._stage is not None and int(stage) != int(self._stage):
            self.episode_events.append((query, step, f"stage {int(stage)}"))
        self._stage = stage
