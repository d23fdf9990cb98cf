"""The end-effector action interface of the A1 tasks (``control_mode="ee_delta"``).

Like ManiSkill's ``pd_ee_target_delta_pos``: the env keeps a TCP *target* pose, an action
moves the target (not the measured TCP), and the arm's position servos are driven to the
joints that inverse kinematics finds for the target, at control rate.

Action (5,) float in [-1, 1] (clipped; shape, dtype and NaN/inf checked as in joint mode):

    ===== ================================================================================
    0:3   TCP position delta (x, y, z) in the world frame; 1 is ``pos_step`` = 2 cm per
          control step (0.4 m/s at 20 Hz).
    3     yaw delta about world z of the down-pointing gripper; 1 is ``yaw_step`` = 0.1 rad
          per control step.
    4     gripper command, absolute: -1 fully open (30 mm per finger), +1 fully closed;
          ``(a + 1) / 2`` is joint mode's command in [0, 1] (0 open, 1 closed).
    ===== ================================================================================

The target's approach axis points down (``ik.down_rotation``), up to the episode's tilt:
a small fixed rotation (within 0.02 rad about the TCP's x and y axes) drawn at reset with
the start pose and kept for the whole episode, so that start poses span every joint
direction (as joint mode's do) and a pose reached later has the same tilt. The
workspace (``EEControlConfig``; TCP position, world frame: the arm base at the origin, +x
away from the robot, +z up) is the box x in [0.15, 0.55] m, y in [-0.30, 0.30] m, z in
[0.015, 0.30] m cut by the arm's reach, the ball of radius 0.58 m about (0, 0, -0.11) m;
the target yaw is kept in [-pi/2, pi/2] (a cube needs at most pi/4). Every pose of that set
is reachable pointing down (checked on a grid). A step that would leave it puts the target
on its boundary: clipped to the box, then moved horizontally onto the ball.

Each step solves damped-least-squares IK for the target, warm-started from the previous
step's IK solution, for at most ``ik_iters`` (3) iterations, stopping early at 1e-5 m /
1e-4 rad; a target that does not move keeps being refined on the next steps. The joint
command sent to the position servos is that solution plus the static gravity torque at it
divided by each servo's stiffness (kp), so that at rest the TCP sits at its target
instead of sagging (by up to ~1 cm) under gravity; joint mode sends its targets as given.
At reset the target is a home pose drawn from the reset's six uniform draws in [-1, 1]
(the draws joint mode scales into joint noise): TCP position home +- 0.5 cm per axis, yaw
+- 0.02 rad and the tilt (``home_pose``; every joint then within 0.07 rad of home); the
arm starts exactly at its IK solution, commanded as above. A policy, or the expert, that
returns home to a position and yaw drawn the same way ends in the start distribution.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from gymnasium import spaces

from .ik import down_rotation

#: the action interfaces of the A1 tasks (make kwarg ``control_mode``): ``joint_pos``
#: absolute joint targets + gripper in [0, 1], (7,); ``ee_delta`` this module's (5,).
CONTROL_MODES: tuple[str, ...] = ("joint_pos", "ee_delta")
EE_ACTION_DIM: int = 5


@dataclass(frozen=True)
class EEControlConfig:
    """Scales, workspace and solver of the ``ee_delta`` interface.

    Attributes:
        pos_step: metres the TCP target moves per control step at action 1 (> 0).
        yaw_step: radians the target yaw turns per control step at action 1 (> 0).
        workspace_low, workspace_high: (3,) corners of the box (m, world frame) the TCP
            target is clipped to; low < high on every axis.
        reach_centre, reach_radius: the ball (m, world frame) the target is then kept in.
        home_tcp: (3,) TCP position of the home pose (m).
        home_pos_noise, home_yaw_noise, home_tilt_noise: half-widths of the uniform
            home-pose draws (m per axis, rad, rad per tilt axis), >= 0.
        yaw_limit: the target yaw is clipped to [-yaw_limit, yaw_limit] (rad, in (0, pi)).
        ik_iters: largest number of IK iterations per control step (>= 1).
        reset_iters: IK iterations that solve the home pose at reset (>= 1).
        damping: Levenberg-Marquardt damping added to J J^T (> 0).
        pos_tol, rot_tol: the IK stops early below both (m, rad).
        step_limit: largest joint change per IK iteration (rad, > 0).
    """

    pos_step: float = 0.02
    yaw_step: float = 0.1
    workspace_low: tuple[float, float, float] = (0.15, -0.30, 0.015)
    workspace_high: tuple[float, float, float] = (0.55, 0.30, 0.30)
    reach_centre: tuple[float, float, float] = (0.0, 0.0, -0.11)
    reach_radius: float = 0.58
    home_tcp: tuple[float, float, float] = (0.28, 0.0, 0.28)
    home_pos_noise: float = 0.005
    home_yaw_noise: float = 0.02
    home_tilt_noise: float = 0.02
    yaw_limit: float = float(np.pi / 2)
    ik_iters: int = 3
    reset_iters: int = 100
    damping: float = 1e-4
    pos_tol: float = 1e-5
    rot_tol: float = 1e-4
    step_limit: float = 0.3

    def __post_init__(self) -> None:
        for name in ("pos_step", "yaw_step", "reach_radius", "damping", "pos_tol", "rot_tol", "step_limit"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
                raise ValueError(f"EEControlConfig.{name} must be a finite number > 0, got {v!r}")
        if not (isinstance(self.yaw_limit, (int, float)) and 0 < self.yaw_limit < np.pi):
            raise ValueError(f"EEControlConfig.yaw_limit must be in (0, pi), got {self.yaw_limit!r}")
        for name in ("ik_iters", "reset_iters"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"EEControlConfig.{name} must be an integer >= 1, got {v!r}")
        lo, hi = np.asarray(self.workspace_low, float), np.asarray(self.workspace_high, float)
        if lo.shape != (3,) or hi.shape != (3,) or not np.all(np.isfinite(lo) & np.isfinite(hi)) or np.any(lo >= hi):
            raise ValueError(f"EEControlConfig.workspace_low/high must be finite (3,) corners with low < high, "
                             f"got {self.workspace_low!r}, {self.workspace_high!r}")
        for name in ("reach_centre", "home_tcp"):
            c = np.asarray(getattr(self, name), float)
            if c.shape != (3,) or not np.all(np.isfinite(c)):
                raise ValueError(f"EEControlConfig.{name} must be a finite (3,) point, got {getattr(self, name)!r}")
        for name in ("home_pos_noise", "home_yaw_noise", "home_tilt_noise"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v >= 0):
                raise ValueError(f"EEControlConfig.{name} must be a finite number >= 0, got {v!r}")


def hold_command(model: mujoco.MjModel, data: mujoco.MjData, q: np.ndarray, kp: np.ndarray,
                 lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Joint command (6,) under which the position servos hold joints ``q`` (6,) at rest:
    ``q + tau_g(q) / kp`` (``tau_g`` the static gravity torque, ``kp`` (6,) each servo's
    stiffness), clipped to [``lo``, ``hi``]. Writes ``data.qpos``; ``data.qvel`` must be zero."""
    n = len(q)
    data.qpos[:n] = q
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    bias = np.zeros(model.nv)
    mujoco.mj_rne(model, data, 0, bias)  # zero velocity: gravity only
    return np.clip(q + bias[:n] / kp, lo, hi)


def servo_stiffness(model: mujoco.MjModel, n_joints: int = 6) -> np.ndarray:
    """(n_joints,) kp of the arm's position actuators (the first ``n_joints``)."""
    return model.actuator_gainprm[:n_joints, 0].copy()


def ee_action_space() -> spaces.Box:
    """Box(-1, 1, (5,), float32): see the module doc."""
    return spaces.Box(-1.0, 1.0, shape=(EE_ACTION_DIM,), dtype=np.float32)


def gripper_command(a: float) -> float:
    """Joint mode's gripper command in [0, 1] (0 open, 1 closed) of an ``ee_delta`` one in
    [-1, 1] (-1 open, +1 closed).

    Example:
        >>> gripper_command(-1.0), gripper_command(0.0), gripper_command(1.0)
        (0.0, 0.5, 1.0)
    """
    return 0.5 * (float(a) + 1.0)


def tcp_yaw(rot: np.ndarray) -> float:
    """Yaw (rad) of a TCP rotation (3, 3): the angle of its finger-opening axis (y) from
    world y about world z (``ik.down_rotation``'s parameter; exact under ``tilt_rotation``)."""
    return float(np.arctan2(-rot[0, 1], rot[1, 1]))


def tilt_rotation(tilt: np.ndarray) -> np.ndarray:
    """(3, 3) rotation by ``tilt[0]`` about the TCP's x axis, then ``tilt[1]`` about its y
    axis (radians), applied in the TCP frame: ``down_rotation(yaw) @ tilt_rotation(tilt)``
    keeps the finger axis' heading, so its yaw stays ``yaw``."""
    ca, sa, cb, sb = np.cos(tilt[0]), np.sin(tilt[0]), np.cos(tilt[1]), np.sin(tilt[1])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, ca, -sa], [0.0, sa, ca]])
    ry = np.array([[cb, 0.0, sb], [0.0, 1.0, 0.0], [-sb, 0.0, cb]])
    return rx @ ry


class EEController:
    """The TCP target and its IK, on its own ``MjData`` (never the simulation's).

    ``reset(u, q_init)`` starts an episode at the home pose of draws ``u`` (6,);
    ``step(action)`` moves the target by a validated (5,) action and returns the arm's joint
    command (6,) and the gripper command in [0, 1]. ``target`` is the current (pos (3,),
    yaw), ``tilt`` (2,) the episode's tilt, ``q`` the IK solution (6,) for the target.
    """

    def __init__(self, model: mujoco.MjModel, config: EEControlConfig = EEControlConfig(),
                 site: str = "tcp", n_joints: int = 6) -> None:
        self.model, self.config, self.n = model, config, n_joints
        self.data = mujoco.MjData(model)
        self.site_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site)
        if self.site_id < 0:
            raise ValueError(f"model has no site named {site!r}")
        self.lo = model.jnt_range[:n_joints, 0].copy()
        self.hi = model.jnt_range[:n_joints, 1].copy()
        self.ws_lo = np.asarray(config.workspace_low, dtype=np.float64)
        self.ws_hi = np.asarray(config.workspace_high, dtype=np.float64)
        self.reach_c = np.asarray(config.reach_centre, dtype=np.float64)
        self._jac = np.zeros((6, model.nv))
        self._eye = config.damping * np.eye(6)
        self._err = np.zeros(6)
        self.pos = np.zeros(3)
        self.yaw = 0.0
        self.tilt = np.zeros(2)
        self._tilt_rot = np.eye(3)
        self.q = np.zeros(n_joints)
        self._rot = down_rotation(0.0)
        # position servos: force = kp (ctrl - q) - kv qdot, so a static torque tau needs
        # ctrl = q + tau / kp
        self._kp = servo_stiffness(model, n_joints)

    @property
    def target(self) -> tuple[np.ndarray, float]:
        """The TCP target: position (3,) (m, world) and yaw (rad)."""
        return self.pos.copy(), float(self.yaw)

    def clip_position(self, pos: np.ndarray) -> np.ndarray:
        """``pos`` (3,) moved into the workspace: clipped to the box, then, if outside the
        reach ball, moved horizontally towards the ball's vertical axis onto its surface
        (the height is kept; this never leaves the box)."""
        p = np.minimum(np.maximum(pos, self.ws_lo), self.ws_hi)
        dx, dy, dz = p - self.reach_c
        r2 = dx * dx + dy * dy
        r_max2 = self.config.reach_radius ** 2 - dz * dz
        if r2 > r_max2:
            k = float(np.sqrt(r_max2 / r2))
            p[0], p[1] = self.reach_c[0] + k * dx, self.reach_c[1] + k * dy
        return p

    def fk(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """TCP position (3,) and rotation (3, 3) at arm joints ``q`` (6,)."""
        self.data.qpos[: self.n] = q
        mujoco.mj_kinematics(self.model, self.data)
        return self.data.site_xpos[self.site_id].copy(), self.data.site_xmat[self.site_id].reshape(3, 3).copy()

    def home_pose(self, u: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
        """The home pose of uniform draws ``u`` (6,) in [-1, 1]: TCP position (3,), yaw and
        tilt (2,), each the home value plus ``u`` times its noise half-width."""
        cfg, u = self.config, np.asarray(u, dtype=np.float64)
        pos = np.asarray(cfg.home_tcp, dtype=np.float64) + cfg.home_pos_noise * u[:3]
        return pos, float(cfg.home_yaw_noise * u[3]), cfg.home_tilt_noise * u[4:6]

    def reset(self, u: np.ndarray, q_init: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Start an episode at the home pose of draws ``u`` (6,) (its tilt kept for the
        episode), solved from joints ``q_init`` (6,).

        Returns the pose's joints (6,) (the reset's start joints) and their command (6,).
        """
        pos, yaw, tilt = self.home_pose(u)
        self.pos = self.clip_position(pos)
        self.yaw = float(np.clip(yaw, -self.config.yaw_limit, self.config.yaw_limit))
        self.tilt = tilt
        self._tilt_rot = tilt_rotation(tilt)
        self._rot = down_rotation(self.yaw) @ self._tilt_rot
        self.q = np.clip(np.asarray(q_init, dtype=np.float64), self.lo, self.hi)
        self.q = self._solve(self.config.reset_iters)
        return self.q.copy(), self._command()

    def start_at(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Start the episode near joints ``q`` (6,) instead (a perturbed start pose): the
        target becomes their TCP position and yaw with the reset's tilt (``reset`` first),
        and the arm starts at that target's IK solution solved from ``q``. The tilt stays
        the home draw's because the controller keeps it all episode: a start with ``q``'s
        own tilt (up to 0.3 rad at the robot dimension's level 5) could never return to a
        home pose. Returns the joints and their command (6,) each."""
        self.q = np.clip(np.asarray(q, dtype=np.float64), self.lo, self.hi)
        pos, rot = self.fk(self.q)
        self.pos = self.clip_position(pos)
        self.yaw = float(np.clip(tcp_yaw(rot), -self.config.yaw_limit, self.config.yaw_limit))
        self._rot = down_rotation(self.yaw) @ self._tilt_rot
        self.q = self._solve(self.config.reset_iters)
        return self.q.copy(), self._command()

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float]:
        """Move the target by ``action`` (5,) in [-1, 1] and solve for it.

        Returns the arm joint command (6,) and the gripper command in [0, 1].
        """
        cfg = self.config
        self.pos = self.clip_position(self.pos + cfg.pos_step * action[:3])
        yaw = min(max(self.yaw + cfg.yaw_step * float(action[3]), -cfg.yaw_limit), cfg.yaw_limit)
        if yaw != self.yaw:
            self.yaw = yaw
            self._rot = down_rotation(yaw) @ self._tilt_rot
        self.q = self._solve(cfg.ik_iters)
        return self._command(), gripper_command(action[4])

    def _command(self) -> np.ndarray:
        """Joint command (6,) holding ``self.q`` at rest: q + gravity torque / kp."""
        return hold_command(self.model, self.data, self.q, self._kp, self.lo, self.hi)

    def _solve(self, iters: int) -> np.ndarray:
        """Damped-least-squares iterations from ``self.q`` towards the target pose."""
        cfg, m, d, sid, err = self.config, self.model, self.data, self.site_id, self._err
        q = self.q.copy()
        t = self._rot
        for it in range(iters + 1):
            d.qpos[: self.n] = q
            mujoco.mj_kinematics(m, d)
            err[:3] = self.pos - d.site_xpos[sid]
            # orientation error 0.5 * sum_i c_i x t_i over the columns (axes) of the current
            # and target rotations: axis * sin(angle) of the rotation from current to target
            c = d.site_xmat[sid].reshape(3, 3)
            err[3] = 0.5 * (c[1] @ t[2] - c[2] @ t[1])
            err[4] = 0.5 * (c[2] @ t[0] - c[0] @ t[2])
            err[5] = 0.5 * (c[0] @ t[1] - c[1] @ t[0])
            if it == iters or (err[:3] @ err[:3] < cfg.pos_tol ** 2 and err[3:] @ err[3:] < cfg.rot_tol ** 2):
                break
            mujoco.mj_comPos(m, d)
            mujoco.mj_jacSite(m, d, self._jac[:3], self._jac[3:], sid)
            jac = self._jac[:, : self.n]
            dq = jac.T @ np.linalg.solve(jac @ jac.T + self._eye, err)
            big = np.abs(dq).max()
            if big > cfg.step_limit:
                dq *= cfg.step_limit / big
            q = np.clip(q + dq, self.lo, self.hi)
        return q
