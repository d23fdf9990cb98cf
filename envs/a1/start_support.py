"""Success judged on the start support: "at home, gripper open" means a pose a reset draws.

The v2 A1 tasks draw the start's gripper command uniform in [0, ``start_grip_max``] and end
their success on the same support, so neither the gripper nor the parked arm can carry a
note that the task is done (``analysis/tells.py``; v1 accepted any joint within 0.1 rad of
home, a ring starts never reach).
"""

from __future__ import annotations

import numpy as np

from .base import N_ARM
from .scene import HOME_QPOS


class StartSupportHome:
    """Mixin for an ``A1TaskEnv``: ``arm_at_home`` is the reset's own home support, judged
    on the commands in force (the policy sets them exactly; the measured pose sags from them
    by friction and gravity). In ``ee_delta`` mode the TCP target within the reset's home
    box and the measured TCP within ``home_tcp_slack`` of it; in ``joint_pos`` mode every
    joint command within the reset's noise of home and the joints within
    ``home_joint_slack`` of their commands; the gripper command within [0,
    ``start_grip_max``] and the fingers within ``finger_slack`` of it; the arm at rest."""

    observe_command = False
    start_grip_max = 0.2
    #: the measured TCP (m) and joints (rad) may sag this far from the commands at home
    home_tcp_slack = 0.003
    home_joint_slack = 0.02
    finger_slack = 0.001

    def arm_at_home(self) -> bool:
        speed = np.abs(self.data.qvel[self._arm_vadr]).max()
        fingers_cmd = self.data.ctrl[N_ARM:].mean()
        grip_ok = (0.0 - 1e-9 <= self.grip_command <= self.start_grip_max + 1e-9
                   and abs(self.finger_opening - fingers_cmd) < self.finger_slack)
        if self.ee_controller is None:
            cmd = self.data.ctrl[:N_ARM]
            arm_ok = (np.abs(cmd - HOME_QPOS).max() <= self.config.home_noise + 1e-9
                      and np.abs(self.arm_qpos - cmd).max() < self.home_joint_slack)
        else:
            cfg = self.ee_controller.config
            pos, yaw = self.ee_controller.target
            arm_ok = (np.abs(pos - np.asarray(cfg.home_tcp)).max() <= cfg.home_pos_noise + 1e-9
                      and abs(yaw) <= cfg.home_yaw_noise + 1e-9
                      and np.linalg.norm(self.tcp_pose()[:3] - pos) < self.home_tcp_slack)
        return bool(arm_ok and grip_ok and speed < 0.05)
