"""Damped-least-squares inverse kinematics for the A1 arm's TCP site.

Used by the scripted experts (privileged planning); the env's ``ee_delta`` interface has
its own few-iteration solver (``ee_control.py``) and shares only ``down_rotation``.
The solver works on its own ``MjData`` so it never disturbs the simulation state.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np


@dataclass(frozen=True)
class IKConfig:
    """Solver settings.

    Attributes:
        max_iters: Newton iterations per solve.
        damping: Levenberg-Marquardt damping added to J J^T.
        pos_tol: position tolerance in metres.
        rot_tol: orientation tolerance in radians (axis-angle norm).
        step_limit: largest joint change per iteration in radians.
    """

    max_iters: int = 200
    damping: float = 1e-3
    pos_tol: float = 1e-4
    rot_tol: float = 1e-3
    step_limit: float = 0.2

    def __post_init__(self) -> None:
        if self.max_iters < 1:
            raise ValueError(f"IKConfig.max_iters must be >= 1, got {self.max_iters}")
        if self.damping <= 0:
            raise ValueError(f"IKConfig.damping must be > 0, got {self.damping}")


def down_rotation(yaw: float) -> np.ndarray:
    """World rotation of a TCP frame whose approach axis (z) points down and whose
    finger-opening axis (y) is horizontal at angle ``yaw`` (radians) from world y.

    Returns: (3, 3) matrix with the frame's axes as columns.
    """
    y_axis = np.array([-np.sin(yaw), np.cos(yaw), 0.0])
    z_axis = np.array([0.0, 0.0, -1.0])
    x_axis = np.cross(y_axis, z_axis)
    return np.stack([x_axis, y_axis, z_axis], axis=1)


class ArmIK:
    """IK over the first ``n_joints`` hinge joints of a model for one site."""

    def __init__(self, model: mujoco.MjModel, site: str = "tcp", n_joints: int = 6,
                 config: IKConfig = IKConfig()) -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        self.site_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site)
        if self.site_id < 0:
            raise ValueError(f"model has no site named {site!r}")
        self.n = n_joints
        self.config = config
        self.lo = model.jnt_range[:n_joints, 0].copy()
        self.hi = model.jnt_range[:n_joints, 1].copy()
        self._jacp = np.zeros((3, model.nv))
        self._jacr = np.zeros((3, model.nv))

    def fk(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """TCP position (3,) and rotation (3, 3) at arm joints ``q`` (6,)."""
        self.data.qpos[: self.n] = q
        mujoco.mj_kinematics(self.model, self.data)
        return self.data.site_xpos[self.site_id].copy(), self.data.site_xmat[self.site_id].reshape(3, 3).copy()

    def solve(self, pos: np.ndarray, rot: np.ndarray, q_init: np.ndarray) -> tuple[np.ndarray, bool]:
        """Joint angles (6,) reaching TCP pose (``pos`` (3,), ``rot`` (3, 3)) from ``q_init``.

        Returns the solution, clipped to the joint limits, and whether it met tolerance.
        """
        cfg = self.config
        q = np.clip(np.asarray(q_init, dtype=np.float64).copy(), self.lo, self.hi)
        err = np.zeros(6)
        for _ in range(cfg.max_iters):
            self.data.qpos[: self.n] = q
            mujoco.mj_kinematics(self.model, self.data)
            mujoco.mj_comPos(self.model, self.data)
            cur_p = self.data.site_xpos[self.site_id]
            cur_r = self.data.site_xmat[self.site_id].reshape(3, 3)
            err[:3] = pos - cur_p
            err[3:] = _rot_error(rot, cur_r)
            if np.linalg.norm(err[:3]) < cfg.pos_tol and np.linalg.norm(err[3:]) < cfg.rot_tol:
                return q, True
            mujoco.mj_jacSite(self.model, self.data, self._jacp, self._jacr, self.site_id)
            jac = np.vstack([self._jacp[:, : self.n], self._jacr[:, : self.n]])
            dq = jac.T @ np.linalg.solve(jac @ jac.T + cfg.damping * np.eye(6), err)
            norm = np.abs(dq).max()
            if norm > cfg.step_limit:
                dq *= cfg.step_limit / norm
            q = np.clip(q + dq, self.lo, self.hi)
        return q, False


def _rot_error(target: np.ndarray, current: np.ndarray) -> np.ndarray:
    """Axis-angle vector (3,) rotating ``current`` onto ``target`` (world frame)."""
    r = target @ current.T
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, r.reshape(-1))
    vel = np.zeros(3)
    mujoco.mju_quat2Vel(vel, quat, 1.0)
    return vel
