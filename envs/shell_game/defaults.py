"""What the wrapper (``env.py``) and the ManiSkill task (``task.py``) share, without
importing ManiSkill: the controller, the instruction and the Panda's rest pose."""

from __future__ import annotations

import numpy as np

#: the controller of TFP/ShellGameTouch-v0 and, by default, of the ManiSkill id (task.py)
DEFAULT_CONTROL_MODE: str = "pd_ee_target_delta_pos"
CONTROL_MODES: tuple[str, ...] = ("pd_ee_target_delta_pos", "pd_ee_delta_pos", "pd_joint_delta_pos",
                                  "pd_joint_target_delta_pos")
REST_QPOS = np.array([0.0, 0.0, 0.0, -2 * np.pi / 3, 0.0, 2 * np.pi / 3, np.pi / 4, 0.04, 0.04])
INSTRUCTION = "touch the mug that hides the red ball"
