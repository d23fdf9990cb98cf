"""The shared A1 work cell: table, lights, static front camera, the arm, and the MJCF
assembly that tasks add their objects to.

World frame: the arm base sits at the origin on the table top (z = 0), +x points away
from the robot into the work area, +z up.
"""

from __future__ import annotations

import numpy as np

from .arm import ARM_DEFAULTS, arm_actuators_mjcf, arm_mjcf

# Home pose: TCP at (0.28, 0, 0.28) pointing straight down (solved with ArmIK).
HOME_QPOS: np.ndarray = np.array([0.001, 1.519, -1.417, -1.571, 1.469, 0.001])
HOME_TCP: np.ndarray = np.array([0.28, 0.0, 0.28])


def _lookat_xyaxes(pos: np.ndarray, target: np.ndarray) -> str:
    """MJCF ``xyaxes`` of a camera at ``pos`` looking at ``target`` with world z up."""
    fwd = target - pos
    fwd /= np.linalg.norm(fwd)
    x = np.cross(fwd, np.array([0.0, 0.0, 1.0]))
    x /= np.linalg.norm(x)
    y = np.cross(x, fwd)
    return " ".join(f"{v:.5f}" for v in (*x, *y))


FRONT_CAMERA_POS = np.array([1.05, 0.0, 0.75])
FRONT_CAMERA_TARGET = np.array([0.3, 0.0, 0.08])


def build_scene_xml(task_bodies: str, *, physics_dt: float, image_size: tuple[int, int],
                    task_assets: str = "", task_defaults: str = "") -> str:
    """Full MJCF of the work cell with a task's bodies added to the world.

    Args:
        task_bodies: MJCF ``<body>``/``<geom>`` elements placed in ``<worldbody>``.
        physics_dt: physics timestep in seconds.
        image_size: (height, width) of offscreen renders; sets the framebuffer.
        task_assets: extra ``<asset>`` children (materials).
        task_defaults: extra ``<default>`` children.
    """
    h, w = image_size
    front = _lookat_xyaxes(FRONT_CAMERA_POS, FRONT_CAMERA_TARGET)
    return f"""
<mujoco model="a1_workcell">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{physics_dt}" integrator="implicitfast" cone="elliptic" impratio="10"
          noslip_iterations="3">
    <flag island="enable"/>
  </option>
  <visual>
    <global offwidth="{max(w, 64)}" offheight="{max(h, 64)}"/>
    <quality shadowsize="0" offsamples="0"/>
    <headlight ambient="0.45 0.45 0.45" diffuse="0.5 0.5 0.5" specular="0 0 0"/>
  </visual>
  <default>
    {ARM_DEFAULTS}
    <default class="prop">
      <geom contype="1" conaffinity="3" group="2" friction="1.0 0.01 0.001" condim="4"
            solref="0.005 1" solimp="0.95 0.99 0.001"/>
    </default>
    <default class="fixture">
      <geom contype="1" conaffinity="3" group="2" friction="0.8 0.01 0.001"/>
    </default>
    {task_defaults}
  </default>
  <asset>
    <material name="table" rgba="0.55 0.45 0.35 1"/>
    <material name="floor" rgba="0.3 0.3 0.32 1"/>
    {task_assets}
  </asset>
  <worldbody>
    <light name="top" pos="0.3 0 1.5" dir="0 0 -1" directional="true" castshadow="false"
           diffuse="0.6 0.6 0.6"/>
    <geom name="floor" type="plane" pos="0 0 -0.75" size="2 2 0.1" material="floor" class="fixture"/>
    <geom name="table" type="box" pos="0.25 0 -0.02" size="0.55 0.6 0.02" material="table" class="fixture"/>
    <camera name="front" pos="{' '.join(f'{v:.4f}' for v in FRONT_CAMERA_POS)}" xyaxes="{front}" fovy="58"/>
    {arm_mjcf()}
    {task_bodies}
  </worldbody>
  <actuator>
    {arm_actuators_mjcf()}
  </actuator>
</mujoco>
"""
