"""The model edits of the image dimensions on a MuJoCo model (the A1 work cell's, or
robosuite's under LIBERO): camera pose, lights, surface colours. The nominal values are
copied once; ``restore`` writes them back, so every reset starts from the model as built.
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

from .spec import recolour


def _axis_quat(axis: np.ndarray, angle: float) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_axisAngle2Quat(q, np.asarray(axis, np.float64), float(angle))
    return q


class ModelEdits:
    """Writes the camera, light and background perturbations into ``model``.

    Args:
        model: the MuJoCo model the renderer draws.
        camera: the static camera's name (the only one the camera dimension moves).
        pivot: (3,) world point the camera orbits (where it looks).
        materials: the names of the surfaces the background dimension recolours (first
            the table, then the walls or floor).
        bodies: ids of fixed bodies (children of the world) the layout dimension shifts
            by editing their ``body_pos`` (free bodies are moved in the state instead).
    """

    def __init__(self, model: mujoco.MjModel, camera: str, pivot: np.ndarray, materials: tuple[str, ...],
                 bodies: tuple[int, ...] = ()) -> None:
        self.model = model
        self.cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
        if self.cam < 0:
            raise ValueError(f"the model has no camera {camera!r}")
        self.mats = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_MATERIAL, m) for m in materials]
        if min(self.mats, default=0) < 0:
            raise ValueError(f"the model lacks a material of {materials}")
        if int(model.cam_bodyid[self.cam]) != 0:
            raise ValueError(f"camera {camera!r} is not fixed in the world frame")
        self.pivot = np.asarray(pivot, np.float64)
        bad = [b for b in bodies if int(model.body_parentid[b]) != 0 or int(model.body_jntnum[b]) != 0]
        if bad:
            raise ValueError(f"bodies {bad} are not fixed children of the world")
        self.bodies = list(bodies)
        self._nominal = {"cam_pos": model.cam_pos[self.cam].copy(), "cam_quat": model.cam_quat[self.cam].copy(),
                         "light_diffuse": model.light_diffuse.copy(), "light_specular": model.light_specular.copy(),
                         "light_dir": model.light_dir.copy(), "mat_rgba": model.mat_rgba[self.mats].copy(),
                         "head_diffuse": model.vis.headlight.diffuse.copy(),
                         "head_ambient": model.vis.headlight.ambient.copy(),
                         "body_pos": model.body_pos[self.bodies].copy()}

    def rebase_bodies(self) -> None:
        """Take the shifted bodies' current ``body_pos`` as their nominal one (for scenes
        whose reset places them afresh, as LIBERO's sampler jitters its fixtures)."""
        self._nominal["body_pos"] = self.model.body_pos[self.bodies].copy()

    def restore(self) -> None:
        """Every edited field back to its value when the model was built."""
        m, n = self.model, self._nominal
        m.cam_pos[self.cam], m.cam_quat[self.cam] = n["cam_pos"], n["cam_quat"]
        m.light_diffuse[:], m.light_specular[:], m.light_dir[:] = n["light_diffuse"], n["light_specular"], n["light_dir"]
        m.mat_rgba[self.mats] = n["mat_rgba"]
        m.vis.headlight.diffuse[:], m.vis.headlight.ambient[:] = n["head_diffuse"], n["head_ambient"]
        m.body_pos[self.bodies] = n["body_pos"]

    def apply(self, params: dict[str, Any]) -> dict[str, Any]:
        """Write the episode's ``params`` (``spec.draw``) of an image dimension; returns what
        was written (JSON-ready), for ``info["perturbation"]``. Other dimensions: nothing."""
        dim, m = params.get("dim"), self.model
        if dim == "camera":
            pos0, quat0 = self._nominal["cam_pos"], self._nominal["cam_quat"]
            v = pos0 - self.pivot
            horiz = np.cross([0.0, 0.0, 1.0], v)
            horiz /= max(float(np.linalg.norm(horiz)), 1e-12)
            q = np.zeros(4)
            mujoco.mju_mulQuat(q, _axis_quat([0.0, 0.0, 1.0], np.deg2rad(params["azimuth_deg"])),
                               _axis_quat(horiz, -np.deg2rad(params["elevation_deg"])))
            rv = np.zeros(3)
            mujoco.mju_rotVecQuat(rv, v, q)
            quat = np.zeros(4)
            mujoco.mju_mulQuat(quat, q, quat0)
            m.cam_pos[self.cam] = self.pivot + params["distance_scale"] * rv
            m.cam_quat[self.cam] = quat
            return {"camera_pos": m.cam_pos[self.cam].round(4).tolist()}
        if dim == "light":
            s = float(params["scale"])
            m.light_diffuse[:] = np.clip(self._nominal["light_diffuse"] * s, 0, 1)
            m.vis.headlight.diffuse[:] = np.clip(self._nominal["head_diffuse"] * s, 0, 1)
            m.vis.headlight.ambient[:] = np.clip(self._nominal["head_ambient"] * s, 0, 1)
            if m.nlight:
                az = np.deg2rad(params["tilt_azimuth_deg"])
                axis = np.array([np.cos(az), np.sin(az), 0.0])
                d = np.zeros(3)
                mujoco.mju_rotVecQuat(d, self._nominal["light_dir"][0], _axis_quat(axis, np.deg2rad(params["tilt_deg"])))
                m.light_dir[0] = d
            return {}
        if dim == "background":
            colours = []
            for k, mat in enumerate(self.mats):
                rgb = recolour(self._nominal["mat_rgba"][k, :3].astype(np.float64), params["magnitude"],
                               params["directions"][k % len(params["directions"])])
                m.mat_rgba[mat, :3] = rgb
                colours.append(rgb.round(4).tolist())
            return {"colours": colours}
        if dim == "layout" and self.bodies and "shift" in params:
            m.body_pos[self.bodies, :2] += np.asarray(params["shift"])
        return {}
