"""TFP/ShellGameTouch-v0 as a standard single-env Gymnasium env with numpy observations.

It owns one ManiSkill ``ShellGameTouchTask`` (``num_envs=1``, CPU PhysX by default) built
once; every reset re-poses objects. The task's facts are in ``task.py``.

Observation (a ``spaces.Dict``; ``instruction`` is a ``spaces.Text`` in every mode):
  - ``state``: ``proprio`` (18,) Panda qpos (9) and qvel (9); ``tcp_pose`` (7,) position
    and wxyz quaternion; ``mugs`` (3, 7) the three mug poses (zeros while they are out of
    the scene, steps 0-4); ``ball`` (3,) the ball's position while it is visible, zeros
    after; ``ball_visible`` (1,) 1.0 while the ball is visible.
  - ``rgb``: ``proprio``, ``tcp_pose``, ``base_rgb`` and ``hand_rgb`` (128, 128, 3) uint8.
  - ``state+rgb``: both.
The oracle index is never observed; ``info`` carries it (``oracle_info``) with the events
``ball_hidden``, ``touched`` and the A1 tasks' ``success`` / ``stage`` / ``failure_tag``.

Action: the task's controller (default ``pd_ee_target_delta_pos``: a TCP position step
of up to 0.1 m per control step along each axis, normalised to [-1, 1], plus the gripper
in [-1, 1]; 1 = open). Out-of-bounds actions are clipped; wrong shapes, dtypes or
non-finite values raise ValueError.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces

from ..spaces import instruction_space, validate_box_action
from .vulkan import require_vulkan

OBS_MODES: tuple[str, ...] = ("state", "rgb", "state+rgb")
CONTROL_MODES: tuple[str, ...] = ("pd_ee_target_delta_pos", "pd_ee_delta_pos", "pd_joint_delta_pos",
                                  "pd_joint_target_delta_pos")
CAMERAS = {"base_rgb": "base_camera", "hand_rgb": "hand_camera"}
STAGES = ("cue", "search", "touched")
IMAGE_SIZE = 128


@dataclass(frozen=True)
class ShellGameConfig:
    """Settings of the single-env wrapper.

    Attributes:
        control_mode: the Panda controller (one of ``CONTROL_MODES``).
        robot_uids: ``panda_wristcam`` (base + hand camera) or ``panda`` (base camera only).
        sim_backend: ``physx_cpu`` (default) or ``physx_cuda``.
        control_dt: seconds per env step (the task runs at 20 Hz; fixed).
        reward_mode: ``normalized_dense`` (default; the original's dense reward / 3),
            ``dense`` (0 during the cue, reaching + static terms, 3 on success) or
            ``sparse`` (1 on success).
        rebuild_on_reset: rebuild the PhysX/SAPIEN scene at every reset (default). With
            ``False`` a reset only re-poses objects (about 20x faster per reset), but
            PhysX keeps per-scene state, so an episode with contacts then depends on the
            episodes before it: the same seed no longer gives the same episode.
    """

    control_mode: str = "pd_ee_target_delta_pos"
    robot_uids: str = "panda_wristcam"
    sim_backend: str = "physx_cpu"
    control_dt: float = 0.05
    reward_mode: str = "normalized_dense"
    rebuild_on_reset: bool = True

    def __post_init__(self) -> None:
        if self.reward_mode not in ("normalized_dense", "dense", "sparse"):
            raise ValueError(f"unknown reward_mode {self.reward_mode!r}; valid: normalized_dense, dense, sparse")
        if self.control_mode not in CONTROL_MODES:
            raise ValueError(f"unknown control_mode {self.control_mode!r}; valid: {', '.join(CONTROL_MODES)}")
        if self.robot_uids not in ("panda_wristcam", "panda"):
            raise ValueError(f"unknown robot_uids {self.robot_uids!r}; valid: panda_wristcam, panda")
        if self.sim_backend not in ("physx_cpu", "physx_cuda"):
            raise ValueError(f"unknown sim_backend {self.sim_backend!r}; valid: physx_cpu, physx_cuda")
        if self.control_dt != 0.05:
            raise ValueError(f"ShellGameTouch runs at 20 Hz (control_dt 0.05), got control_dt={self.control_dt}")


def _box(shape: tuple[int, ...], low: float = -np.inf, high: float = np.inf) -> spaces.Box:
    return spaces.Box(low, high, shape=shape, dtype=np.float32)


class ShellGameTouchEnv(gym.Env):
    """MIKASA-Robo's ShellGameTouch on ManiSkill3 (see ``task.py``), one env, numpy I/O."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(self, obs_mode: str = "state", render_mode: str | None = None, **config: Any) -> None:
        if obs_mode not in OBS_MODES:
            raise ValueError(f"unknown obs_mode {obs_mode!r}; valid obs modes: {', '.join(OBS_MODES)}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"unknown render_mode {render_mode!r}; valid: None, 'rgb_array'")
        self.config = ShellGameConfig(**config)
        self.obs_mode, self.render_mode = obs_mode, render_mode
        require_vulkan()
        from .task import INSTRUCTION, ShellGameTouchTask

        self.instruction = INSTRUCTION
        self.cameras = {k: v for k, v in CAMERAS.items()
                        if "rgb" in obs_mode and (k != "hand_rgb" or self.config.robot_uids == "panda_wristcam")}
        self.task = ShellGameTouchTask(
            num_envs=1, obs_mode="rgb" if self.cameras else "state_dict", reward_mode=self.config.reward_mode,
            control_mode=self.config.control_mode, robot_uids=self.config.robot_uids,
            sim_backend=self.config.sim_backend, render_mode="rgb_array" if render_mode else None,
            reconfiguration_freq=1 if self.config.rebuild_on_reset else 0)
        single = self.task.single_action_space
        self.action_space = spaces.Box(single.low.astype(np.float32), single.high.astype(np.float32), dtype=np.float32)
        obs = {"proprio": _box((18,)), "tcp_pose": _box((7,))}
        if "state" in obs_mode:
            obs.update(mugs=_box((3, 7)), ball=_box((3,)), ball_visible=_box((1,), 0.0, 1.0))
        for key in self.cameras:
            obs[key] = spaces.Box(0, 255, (IMAGE_SIZE, IMAGE_SIZE, 3), np.uint8)
        obs["instruction"] = instruction_space()
        self.observation_space = spaces.Dict(obs)
        self._last_info: dict[str, Any] = {}

    # ------------------------------------------------------------------ API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Options: ``ball_mug`` (0, 1 or 2) puts the ball under that mug and leaves every
        other draw of the seed unchanged (for analysis; evaluation never sets it)."""
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = sorted(set(options) - {"ball_mug"})
        if unknown:
            raise ValueError(f"unknown reset option(s) {unknown} for ShellGameTouchEnv; valid options: ball_mug")
        if options.get("ball_mug") not in (None, 0, 1, 2):
            raise ValueError(f"reset option ball_mug must be 0, 1 or 2 (left, centre, right), got {options['ball_mug']!r}")
        if seed is None:
            seed = int(self.np_random.integers(2**31 - 1))
        raw, info = self.task.reset(seed=int(seed), options=options)
        info = self._info(info)
        self._last_info = info
        return self._observation(raw), info

    def step(self, action: Any):
        act = validate_box_action(action, self.action_space)
        raw, reward, terminated, truncated, info = self.task.step(torch.as_tensor(act, dtype=torch.float32))
        info = self._info(info)
        self._last_info = info
        return (self._observation(raw), float(_scalar(reward)), bool(_scalar(terminated)),
                bool(_scalar(truncated)), info)

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            return None
        return _np(self.task.render())[0]

    def close(self) -> None:
        task = getattr(self, "task", None)
        if task is not None:
            task.close()
            self.task = None

    # ------------------------------------------------------ privileged state
    @property
    def oracle_index(self) -> int:
        """The mug (0 left, 1 centre, 2 right: -y to +y) hiding the ball. Privileged."""
        return int(self.task.oracle_info[0])

    def mug_positions(self) -> np.ndarray:
        """(3, 3) the mugs' table positions (also while they are lifted out). Privileged."""
        return _np(self.task.mug_table_xyz[0]).astype(np.float64)

    def tcp_position(self) -> np.ndarray:
        return _np(self.task.agent.tcp.pose.p[0]).astype(np.float64)

    def controller_target(self) -> np.ndarray:
        """(3,) the end-effector controller's current target position in the world frame
        (the controller keeps it in the robot's root frame, which is only translated)."""
        ctrl = self.task.agent.controller.controllers["arm"]
        root = _np(self.task.agent.robot.pose.p[0])
        return (_np(ctrl._target_pose.p[0]) + root).astype(np.float64)

    @property
    def elapsed_steps(self) -> int:
        return int(_scalar(self.task.elapsed_steps))

    # -------------------------------------------------------------- helpers
    def _observation(self, raw: dict) -> dict[str, Any]:
        agent, extra = raw["agent"], raw["extra"]
        out: dict[str, Any] = {
            "proprio": np.concatenate([_np(agent["qpos"])[0], _np(agent["qvel"])[0]]).astype(np.float32),
            "tcp_pose": _np(extra["tcp_pose"])[0].astype(np.float32),
        }
        if "state" in self.obs_mode:
            out["mugs"] = _np(extra["mug_poses"])[0].reshape(3, 7).astype(np.float32)
            out["ball"] = _np(extra["ball_pos"])[0].astype(np.float32)
            out["ball_visible"] = _np(extra["ball_visible"])[0].astype(np.float32)
        for key, cam in self.cameras.items():
            out[key] = _np(raw["sensor_data"][cam]["rgb"])[0].astype(np.uint8)
        out["instruction"] = self.instruction
        return out

    def _info(self, raw: dict) -> dict[str, Any]:
        success = bool(_scalar(raw["success"]))
        hidden = bool(_scalar(raw["ball_hidden"]))
        touched = bool(_scalar(raw["is_obj_placed"]))
        wrong = bool(_scalar(raw["near_wrong_mug"]))
        stage = 2 if success else int(hidden)
        tag = None if success else ("Target" if wrong else "Exec")
        return {"success": success, "stage": stage, "stage_name": STAGES[stage],
                "oracle_info": int(_scalar(raw["oracle_info"])), "ball_hidden": hidden, "touched": touched,
                "near_wrong_mug": wrong, "robot_static": bool(_scalar(raw["is_robot_static"])),
                "tcp_to_goal_dist": float(_scalar(raw["tcp_to_goal_dist"])),
                "elapsed_steps": int(_scalar(raw["elapsed_steps"])), "failure_tag": tag}


def _np(x: Any) -> np.ndarray:
    return x.detach().cpu().numpy() if hasattr(x, "detach") else np.asarray(x)


def _scalar(x: Any):
    return _np(x).reshape(-1)[0]
