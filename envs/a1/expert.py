"""Motion primitives shared by the A1 scripted experts.

An expert reads privileged simulator state (``env.unwrapped``) and turns a task plan
into a queue of 7-D actions (joint targets + gripper), planned one segment at a time
from the state at the moment the segment is planned. Every segment is a straight
Cartesian TCP path with a minimum-jerk time profile, solved to joint targets with IK,
so chunks are smooth; durations are scaled by seeded random factors and separated by
seeded random pauses, so timing varies between demonstrations.

One signature for every expert::

    expert = SomeExpert(rng)            # rng: np.random.Generator
    expert.reset(env)                   # after env.reset()
    action = expert.act(env)            # (7,) next action, consumed
    chunk = expert.predict_chunk(env, H)  # (H, 7) next H actions, not consumed
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from ..motion import min_jerk
from .base import A1TaskEnv, N_ARM
from .ik import ArmIK, down_rotation
from .scene import HOME_QPOS


@dataclass(frozen=True)
class ExpertConfig:
    """Timing and geometry of the scripted motions.

    Attributes:
        tcp_speed: nominal TCP speed in m/s for Cartesian moves.
        min_steps: shortest move, in control steps.
        speed_jitter: durations are scaled by a factor uniform in [1 - j, 1 + j].
        max_pause: largest random pause between segments, control steps.
        max_start_wait: largest random wait at home before the first motion.
        hover: height above a grasp/place point for approach and retreat (m).
        grip_steps: steps to close or open the gripper.
    """

    tcp_speed: float = 0.35
    min_steps: int = 6
    speed_jitter: float = 0.25
    max_pause: int = 4
    max_start_wait: int = 12
    hover: float = 0.09
    grip_steps: int = 5

    def __post_init__(self) -> None:
        if self.tcp_speed <= 0:
            raise ValueError(f"ExpertConfig.tcp_speed must be > 0, got {self.tcp_speed}")
        if not 0 <= self.speed_jitter < 1:
            raise ValueError(f"ExpertConfig.speed_jitter must be in [0, 1), got {self.speed_jitter}")


class A1Expert:
    """Base of the A1 experts: a segment planner over a task-specific plan generator."""

    def __init__(self, rng: np.random.Generator, config: ExpertConfig = ExpertConfig()) -> None:
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"expert needs an np.random.Generator, got {type(rng).__name__}")
        self.rng = rng
        self.config = config
        self._queue: deque[np.ndarray] = deque()
        self._plan: Iterator[list[np.ndarray]] | None = None
        self._ik: ArmIK | None = None
        self._env: A1TaskEnv | None = None

    # ------------------------------------------------------------------ API
    def reset(self, env) -> None:
        env = env.unwrapped
        if self._ik is None or self._ik.model is not env.model:
            self._ik = ArmIK(env.model)
        self._env = env
        self._queue.clear()
        self._q = env.arm_qpos.copy()
        self._grip = 0.0
        self._pos, rot = self._ik.fk(self._q)
        self._yaw = float(np.arctan2(-rot[0, 1], rot[1, 1]))
        self._plan = self.plan(env)

    def act(self, env) -> np.ndarray:
        self._fill(1)
        return self._queue.popleft()

    def predict_chunk(self, env, horizon: int) -> np.ndarray:
        if horizon < 1:
            raise ValueError(f"horizon must be >= 1, got {horizon}")
        self._fill(horizon)
        return np.stack([self._queue[i] for i in range(horizon)])

    def plan(self, env: A1TaskEnv) -> Iterator[list[np.ndarray]]:
        """Yield the task's segments; each ``yield`` is planned from the live state."""
        raise NotImplementedError

    # ------------------------------------------------------------ primitives
    def _fill(self, n: int) -> None:
        if self._plan is None:
            raise RuntimeError("call expert.reset(env) after env.reset() before acting")
        while len(self._queue) < n:
            seg = next(self._plan, None)
            if seg is None:  # plan finished: hold the last command
                seg = [self._action()]
            self._queue.extend(seg)

    def _action(self) -> np.ndarray:
        return np.concatenate([self._q, [self._grip]]).astype(np.float32)

    def _scale(self, steps: float) -> int:
        j = self.config.speed_jitter
        return max(self.config.min_steps, int(round(steps * self.rng.uniform(1 - j, 1 + j))))

    def move(self, pos: np.ndarray, yaw: float, speed: float | None = None) -> list[np.ndarray]:
        """Straight-line TCP move to ``pos`` (3,) with the gripper pointing down at ``yaw``."""
        pos = np.asarray(pos, dtype=np.float64)
        dist = float(np.linalg.norm(pos - self._pos)) + 0.05 * abs(yaw - self._yaw)
        n = self._scale(dist / ((speed or self.config.tcp_speed) * self._env.config.control_dt))
        start_p, start_yaw = self._pos.copy(), self._yaw
        out = []
        for s in min_jerk(n):
            p = start_p + s * (pos - start_p)
            y = start_yaw + s * (yaw - start_yaw)
            self._q, _ = self._ik.solve(p, down_rotation(y), self._q)
            out.append(self._action())
        self._pos, self._yaw = pos, yaw
        return out

    def move_joints(self, q_target: np.ndarray) -> list[np.ndarray]:
        """Joint-space minimum-jerk move (used to return exactly to a home pose)."""
        start = self._q.copy()
        n = self._scale(np.abs(q_target - start).max() / (1.2 * self._env.config.control_dt))
        out = []
        for s in min_jerk(n):
            self._q = start + s * (q_target - start)
            out.append(self._action())
        self._pos, rot = self._ik.fk(self._q)
        self._yaw = float(np.arctan2(-rot[0, 1], rot[1, 1]))
        return out

    def gripper(self, value: float) -> list[np.ndarray]:
        start = self._grip
        out = []
        for s in min_jerk(self.config.grip_steps):
            self._grip = start + s * (value - start)
            out.append(self._action())
        out += [self._action()] * 3  # let the fingers settle
        return out

    def pause(self, max_steps: int | None = None) -> list[np.ndarray]:
        n = int(self.rng.integers(0, (self.config.max_pause if max_steps is None else max_steps) + 1))
        return [self._action()] * n

    def go_home(self) -> list[np.ndarray]:
        """Return to a home pose drawn like the env's reset pose (same distribution)."""
        noise = self._env.config.home_noise
        target = HOME_QPOS + self.rng.uniform(-noise, noise, size=N_ARM)
        return self.move_joints(target)

    def pick(self, pos: np.ndarray, yaw: float) -> Iterator[list[np.ndarray]]:
        """Approach, descend, grasp and lift a block centred at ``pos``."""
        hover = np.array([0.0, 0.0, self.config.hover])
        yield self.move(pos + hover, yaw) + self.pause()
        yield self.move(pos + np.array([0, 0, 0.002]), yaw, speed=0.12)
        yield self.gripper(1.0)
        yield self.move(pos + hover + np.array([0, 0, 0.02]), yaw, speed=0.15)

    def place(self, pos: np.ndarray, yaw: float) -> Iterator[list[np.ndarray]]:
        """Carry the held block above ``pos``, lower it, release and retreat."""
        hover = np.array([0.0, 0.0, self.config.hover + 0.02])
        yield self.move(pos + hover, yaw)
        yield self.move(pos + np.array([0, 0, 0.006]), yaw, speed=0.1)
        yield self.gripper(0.0)
        yield self.move(pos + hover, yaw, speed=0.15) + self.pause()


def wrap_quarter_turn(yaw: float) -> float:
    """A cube's yaw folded into [-pi/4, pi/4) (its four-fold symmetry)."""
    return float((yaw + np.pi / 4) % (np.pi / 2) - np.pi / 4)


def yaw_of_quat(q: np.ndarray) -> float:
    """Yaw (rad) of a (w, x, y, z) quaternion."""
    w, x, y, z = q
    return float(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))
