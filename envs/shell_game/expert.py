"""Scripted expert of TFP/ShellGameTouch-v0 (privileged: it reads the oracle index).

It plans the whole episode at reset as a path of the end-effector controller's target
(``pd_ee_target_delta_pos``: each action moves the target by up to 0.1 m per axis, so an
open-loop plan is exact) and emits the path's steps as normalised actions; where the
controller's target is off the planned path by more than ``REJOIN_TOL`` when a chunk is
asked for (noise injected into a demonstration, a learner in control), the chunk's first
action steps back onto the path instead:

1. hold still through the cue (steps 0-4) and a seeded 0-2 extra steps;
2. move to a hover point above the cluster centre (seeded jitter), the same for every
   answer;
3. wait there until ``BRANCH_STEP`` at least: no action that depends on the answer comes
   before it, so a chunk planned while the ball was visible (a query at step <= 4 covers
   at most H = 10 steps) never carries the answer forward; it must be remembered;
4. move above the correct mug, descend to touch height over it, hold still (success).

Moves have minimum-jerk timing with seeded speed factors. Signature as every expert:
``ShellGameExpert(rng)``, ``reset(env)``, ``act(env)``, ``predict_chunk(env, H)``.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from ..motion import min_jerk

POS_SCALE = 0.1   # the controller's metres per unit action
#: metres off the planned path from which the next action steps back onto it (well above
#: the float32 rounding of the controller's target, so an undisturbed episode is the plan)
REJOIN_TOL = 1e-4


@dataclass(frozen=True)
class ShellGameExpertConfig:
    """Geometry and timing of the scripted touch.

    Attributes:
        tcp_speed: nominal TCP speed (m/s).
        speed_jitter: move durations scaled by U[1 - j, 1 + j].
        min_steps: shortest move (control steps).
        hover_height: height of the answer-independent hover point (m).
        above_height: height above the chosen mug before descending (m).
        touch_height: TCP height when touching (the mug's closed end is at 0.08 m).
        branch_step: the first step that may depend on the answer.
        max_extra_wait: largest seeded wait after the cue (steps).
    """

    tcp_speed: float = 0.3
    speed_jitter: float = 0.2
    min_steps: int = 6
    hover_height: float = 0.22
    above_height: float = 0.16
    touch_height: float = 0.10
    branch_step: int = 16
    max_extra_wait: int = 2


class ShellGameExpert:
    """Open-loop touch of the correct mug (see the module docstring)."""

    def __init__(self, rng: np.random.Generator, config: ShellGameExpertConfig = ShellGameExpertConfig()) -> None:
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"expert needs an np.random.Generator, got {type(rng).__name__}")
        self.rng, self.config = rng, config
        self._queue: deque[np.ndarray] = deque()

    def reset(self, env) -> None:
        env = env.unwrapped
        if env.config.control_mode != "pd_ee_target_delta_pos":
            raise ValueError(f"ShellGameExpert drives control_mode 'pd_ee_target_delta_pos', the env uses "
                             f"{env.config.control_mode!r}")
        cfg, rng = self.config, self.rng
        self._dt = env.config.control_dt
        start = env.controller_target()
        mugs = env.mug_positions()
        centre = mugs[1]
        goal = mugs[env.oracle_index]
        path: list[np.ndarray] = [start] * (5 + int(rng.integers(0, cfg.max_extra_wait + 1)))
        hover = np.array([centre[0], centre[1], cfg.hover_height]) + rng.uniform(-0.01, 0.01, 3)
        path += self._move(path[-1], hover)
        path += [hover] * max(0, cfg.branch_step - len(path))
        above = np.array([goal[0], goal[1], cfg.above_height])
        path += self._move(path[-1], above)
        path += self._move(path[-1], np.array([goal[0], goal[1], cfg.touch_height]))
        targets = np.array([start, *path])
        deltas = np.diff(targets, axis=0) / POS_SCALE
        if np.abs(deltas).max() > 1.0:
            raise RuntimeError(f"planned TCP step {np.abs(deltas).max() * POS_SCALE:.3f} m exceeds the controller's "
                               f"{POS_SCALE} m; lower tcp_speed")
        self._queue = deque(np.concatenate([deltas, np.ones((len(deltas), 1))], 1))
        self._path = deque(targets[:-1])   # the target each queued action starts from
        self._end = targets[-1]            # where it holds once the plan is done
        self._env = env

    def _move(self, a: np.ndarray, b: np.ndarray) -> list[np.ndarray]:
        cfg = self.config
        dist = float(np.linalg.norm(b - a))
        factor = self.rng.uniform(1 - cfg.speed_jitter, 1 + cfg.speed_jitter)
        n = max(cfg.min_steps, int(np.ceil(dist / cfg.tcp_speed / self._dt * factor)))
        return [a + (b - a) * s for s in min_jerk(n)]

    def _next(self, i: int) -> np.ndarray:
        return self._queue[i] if i < len(self._queue) else np.array([0.0, 0.0, 0.0, 1.0])

    def _first(self) -> np.ndarray:
        """The next action, stepping back onto the path if the controller's target left it."""
        action = self._next(0).copy()
        off = self._env.controller_target() - (self._path[0] if self._path else self._end)
        if np.abs(off).max() > REJOIN_TOL:
            action[:3] = np.clip(action[:3] - off / POS_SCALE, -1.0, 1.0)
        return action

    def act(self, env) -> np.ndarray:
        """(4,) the next action, consumed (holding still once the plan is done)."""
        action = self._first()
        if self._queue:
            self._queue.popleft()
            self._path.popleft()
        return action.astype(np.float32)

    def predict_chunk(self, env, horizon: int) -> np.ndarray:
        """(H, 4) the next ``horizon`` actions, not consumed."""
        return np.stack([self._first()] + [self._next(i) for i in range(1, horizon)]).astype(np.float32)
