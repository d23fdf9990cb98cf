"""Motion primitives shared by the A1 scripted experts.

An expert reads privileged simulator state (``env.unwrapped``) and turns a task plan
into a queue of actions, planned one segment at a time from the state at the moment the
segment is planned. Every segment is a straight Cartesian TCP path with a minimum-jerk
time profile, so chunks are smooth; durations are scaled by seeded random factors and
separated by seeded random pauses, so timing varies between demonstrations.

The env's ``control_mode`` picks what the queue holds. ``joint_pos``: (7,) joint targets
(each path point solved with IK) + gripper in [0, 1]. ``ee_delta``: the path points
themselves (TCP position, yaw and the gripper command in [-1, 1]); each action is the
normalised delta that steps the env's TCP target to the next point, computed when it is
asked for from the target the env holds then (the expert replays the env's target
arithmetic, so a chunk's later deltas follow the target its earlier ones will leave).
An action that was not executed as planned (noise injected into a demonstration,
``tfp_bench.harness.demo_noise``, or a learner in control) is thereby corrected at the
next query instead of offsetting the rest of the episode; without such a disturbance the
deltas are the ones an open-loop replay gives, bit for bit. A segment is lengthened where
needed so that no step exceeds the interface's limits (2 cm per axis, 0.1 rad), and the
move home goes to a TCP position and yaw drawn like an ``ee_delta`` reset's
(``EEController.home_pose``). The seeded draws are the same in both modes.

One signature for every expert::

    expert = SomeExpert(rng)            # rng: np.random.Generator
    expert.reset(env)                   # after env.reset()
    action = expert.act(env)            # (Da,) next action, consumed
    chunk = expert.predict_chunk(env, H)  # (H, Da) next H actions, not consumed
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from ..motion import min_jerk
from .base import N_ARM, A1TaskEnv
from .ee_control import hold_command, servo_stiffness, tcp_yaw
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
    """Base of the A1 experts: a segment planner over a task-specific plan generator.

    ``gravity_feedforward`` (class attribute, False by default): in ``joint_pos`` mode, send
    the joints of Cartesian moves as the command that holds them against gravity (what the
    ``ee_delta`` controller does), so the TCP stops where planned instead of sagging by up
    to ~1 cm; the move home stays a plain joint target, like a reset's.
    """

    gravity_feedforward: bool = False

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
        self._grip = env.grip_command  # 0 (open) but where the task draws the start's command
        self._ee = env.ee_controller  # None in joint_pos mode
        self._hold = False  # joint_pos + gravity_feedforward: command the holding joints
        self._kp = servo_stiffness(env.model)
        if self._ee is None:
            self._pos, rot = self._ik.fk(self._q)
            self._yaw = float(np.arctan2(-rot[0, 1], rot[1, 1]))
        else:  # the env's TCP target, as the env will have it after each queued action
            self._pos, self._yaw = self._ee.target
            self._cmd_pos, self._cmd_yaw = self._pos.copy(), self._yaw
        self._plan = self.plan(env)

    def act(self, env) -> np.ndarray:
        self._fill(1)
        return self._actions([self._queue.popleft()])[0]

    def predict_chunk(self, env, horizon: int) -> np.ndarray:
        if horizon < 1:
            raise ValueError(f"horizon must be >= 1, got {horizon}")
        self._fill(horizon)
        return np.stack(self._actions([self._queue[i] for i in range(horizon)]))

    def _actions(self, entries: list[np.ndarray]) -> list[np.ndarray]:
        """The actions of queue entries: as queued in ``joint_pos`` mode; in ``ee_delta``
        mode the deltas through the path points (x, y, z, yaw, gripper) from the env's TCP
        target now, with the env's arithmetic (clipping included) carried along."""
        if self._ee is None:
            return entries
        cfg = self._ee.config
        pos, yaw = self._ee.target
        out = []
        for e in entries:
            a = np.empty(5)
            a[:3] = (e[:3] - pos) / cfg.pos_step
            a[3] = (e[3] - yaw) / cfg.yaw_step
            a[4] = e[4]
            a = np.clip(a, -1.0, 1.0).astype(np.float32)
            act = a.astype(np.float64)
            pos = self._ee.clip_position(pos + cfg.pos_step * act[:3])
            yaw = min(max(yaw + cfg.yaw_step * float(act[3]), -cfg.yaw_limit), cfg.yaw_limit)
            out.append(a)
        return out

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
        """The current command: joints + gripper, or (``ee_delta``) no motion + gripper."""
        if self._ee is not None:
            return self._ee_action(self._cmd_pos, self._cmd_yaw)
        if self._hold:
            q = hold_command(self._ik.model, self._ik.data, self._q, self._kp, self._ik.lo, self._ik.hi)
            return np.concatenate([q, [self._grip]]).astype(np.float32)
        return np.concatenate([self._q, [self._grip]]).astype(np.float32)

    def _ee_action(self, pos: np.ndarray, yaw: float) -> np.ndarray:
        """The ``ee_delta`` queue entry of a path point: (``pos``, ``yaw``, the gripper
        command in [-1, 1]) (5,); the planned target follows it as the env's target
        would (its own arithmetic, clipping included), for the points planned next."""
        cfg = self._ee.config
        grip = 2.0 * self._grip - 1.0
        step = np.clip(np.r_[(pos - self._cmd_pos) / cfg.pos_step, (yaw - self._cmd_yaw) / cfg.yaw_step],
                       -1.0, 1.0).astype(np.float32).astype(np.float64)
        self._cmd_pos = self._ee.clip_position(self._cmd_pos + cfg.pos_step * step[:3])
        self._cmd_yaw = min(max(self._cmd_yaw + cfg.yaw_step * float(step[3]), -cfg.yaw_limit), cfg.yaw_limit)
        return np.r_[np.asarray(pos, dtype=np.float64), float(yaw), grip]

    def _ee_steps(self, n: int, dist: float, dyaw: float) -> int:
        """``n``, lengthened until no step of a minimum-jerk move of ``dist`` (m, largest
        axis) and ``dyaw`` (rad) exceeds the ``ee_delta`` limits."""
        cfg = self._ee.config
        while True:
            peak = float(np.max(np.diff(np.concatenate([[0.0], min_jerk(n)]))))
            if peak * dist <= 0.999 * cfg.pos_step and peak * dyaw <= 0.999 * cfg.yaw_step:
                return n
            n += 1

    def _scale(self, steps: float) -> int:
        j = self.config.speed_jitter
        return max(self.config.min_steps, int(round(steps * self.rng.uniform(1 - j, 1 + j))))

    def move(self, pos: np.ndarray, yaw: float, speed: float | None = None) -> list[np.ndarray]:
        """Straight-line TCP move to ``pos`` (3,) with the gripper pointing down at ``yaw``."""
        pos = np.asarray(pos, dtype=np.float64)
        dist = float(np.linalg.norm(pos - self._pos)) + 0.05 * abs(yaw - self._yaw)
        n = self._scale(dist / ((speed or self.config.tcp_speed) * self._env.config.control_dt))
        start_p, start_yaw = self._pos.copy(), self._yaw
        if self._ee is not None:
            n = self._ee_steps(n, float(np.abs(pos - start_p).max()), abs(yaw - start_yaw))
        self._hold = self.gravity_feedforward
        out = []
        for s in min_jerk(n):
            p = start_p + s * (pos - start_p)
            y = start_yaw + s * (yaw - start_yaw)
            if self._ee is not None:
                out.append(self._ee_action(p, y))
                continue
            self._q, _ = self._ik.solve(p, down_rotation(y), self._q)
            out.append(self._action())
        self._pos, self._yaw = pos, yaw
        return out

    def move_joints(self, q_target: np.ndarray) -> list[np.ndarray]:
        """Joint-space minimum-jerk move (used to return exactly to a home pose); in
        ``ee_delta`` mode a Cartesian move to the pointing-down pose of ``q_target`` (6,)."""
        if self._ee is not None:
            pos, rot = self._ik.fk(q_target)
            return self.move(pos, tcp_yaw(rot))
        start = self._q.copy()
        if self._hold:  # start from the last command, the holding joints
            start = hold_command(self._ik.model, self._ik.data, start, self._kp, self._ik.lo, self._ik.hi)
        self._hold = False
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
        """Return to a home pose drawn like the env's reset pose (same distribution): home
        joints + noise, or in ``ee_delta`` mode a home TCP position and yaw (the env keeps
        the episode's tilt). Where the task draws the start's gripper command (the v2
        tasks' ``start_grip_max``), the gripper is first set to a command drawn the same way."""
        grip = []
        if self._env.start_grip_max > 0:
            grip = self.gripper(float(self.rng.uniform(0.0, self._env.start_grip_max)))
        if self._ee is not None:
            pos, yaw, _ = self._ee.home_pose(self.rng.uniform(-1.0, 1.0, size=N_ARM))
            return grip + self.move(pos, yaw)
        noise = self._env.config.home_noise
        target = HOME_QPOS + self.rng.uniform(-noise, noise, size=N_ARM)
        return grip + self.move_joints(target)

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
