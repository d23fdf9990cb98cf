"""The ManiSkill3 task behind TFP/ShellGameTouch-v0 (MIKASA-Robo's protocol): a batched
``BaseEnv`` registered with ManiSkill as ``TFP-ShellGameTouch-v0``.

The task itself (Task Description, Randomizations, Success Conditions, Memory
Requirement, the differences from the original) is written once, in the docstring of
``env.py:ShellGameTouchEnv``; this module implements it for any ``num_envs``, on CPU or
GPU PhysX (``num_envs > 1`` with ``sim_backend="physx_cuda"`` where CUDA exists, after
importing this module).

Reset: one CPU env rebuilds its scene at every reset (``reconfiguration_freq=1``, the
default for ``num_envs == 1``), like the original's, because a re-posed scene keeps PhysX
state that makes episodes depend on earlier ones; ``reconfiguration_freq=0`` re-poses
instead, and batched envs keep one scene. A rebuild runs ManiSkill's forced
``gc.collect()``, most of the original's reset time, only every ``GC_EVERY``-th time
(see ``_clear``; timings in benchmarks/README.md).

Defaults as ManiSkill users make it (``gym.make("TFP-ShellGameTouch-v0")``): the
controller is ``pd_ee_target_delta_pos``, the 4-D end-effector one of
TFP/ShellGameTouch-v0 (``defaults.DEFAULT_CONTROL_MODE``; ``control_mode=`` picks another).
``evaluate()`` (ManiSkill's ``info``) holds ManiSkill's ``success`` and ``fail``
booleans: ``success`` is the task's success condition; ``fail`` means the episode ended
at a wrong mug: at its last step (step 90, ``MAX_EPISODE_STEPS``) without success and
with the TCP within ``GOAL_THRESH`` (0.08 m) of a mug that does not hide the ball. A
wrong mug passed on the way, or rested at and left, is no fail, so ``fail`` ends no
episode early (ManiSkill terminates on ``success | fail``) and the task's rules stay
as they were. ``sparse`` reward stays 1 on success and 0 otherwise (ManiSkill's default
sparse reward would subtract ``fail``). Privileged values (``oracle_info``,
``near_wrong_mug``, ``fail``...) are only in ``info``; the observation's extras are
``_get_obs_extra``'s.
"""

from __future__ import annotations

import gc
from typing import Any

import numpy as np
import sapien
import torch
from mani_skill.agents.robots import Panda, PandaWristCam
from mani_skill.envs.sapien_env import BaseEnv
from mani_skill.sensors.camera import CameraConfig
from mani_skill.utils import sapien_utils
from mani_skill.utils.building import actors
from mani_skill.utils.registration import register_env
from mani_skill.utils.scene_builder.table import TableSceneBuilder
from mani_skill.utils.structs.pose import Pose

from ..registry import TASKS
from . import mug
from .defaults import DEFAULT_CONTROL_MODE, INSTRUCTION, REST_QPOS  # noqa: F401  (INSTRUCTION named from here too)

MANISKILL_ID = "TFP-ShellGameTouch-v0"
MAX_EPISODE_STEPS = TASKS["TFP/ShellGameTouch-v0"].max_episode_steps  # one definition: the task table


def tilted(direction: tuple[float, ...], tilt_deg: float, azimuth_deg: float) -> np.ndarray:
    """The unit vector of ``direction`` turned by ``tilt_deg`` towards the perpendicular
    at ``azimuth_deg`` (measured in the plane normal to it from its component along z).

    Example:
        >>> v = tilted((0.0, 0.0, -1.0), 90.0, 0.0)
        >>> [round(float(c), 6) + 0.0 for c in v]
        [1.0, 0.0, 0.0]
    """
    d = np.asarray(direction, np.float64)
    d = d / np.linalg.norm(d)
    ref = np.array([0.0, 0.0, 1.0]) if abs(d[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    e1 = ref - d * (ref @ d)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(d, e1)
    t, a = np.deg2rad(tilt_deg), np.deg2rad(azimuth_deg)
    return np.cos(t) * d + np.sin(t) * (np.cos(a) * e1 + np.sin(a) * e2)


def tint_textures(actor: Any, tint: tuple[float, float, float]) -> int:
    """Multiply the colour texture of every visual part of ``actor`` by ``tint`` (RGB in
    [0, 1]): a new texture from the old one's pixels, set on the material (SAPIEN draws a
    textured part with its texture, not its ``base_color``, and takes a material's new
    texture only before the scene's first render, so this runs at build time). Untextured
    parts get ``base_color`` times ``tint``. Returns how many parts were tinted."""
    scale = np.asarray([*tint, 1.0], np.float32)
    n = 0
    for entity in actor._objs:
        for comp in entity.components:
            if not isinstance(comp, sapien.render.RenderBodyComponent):
                continue
            for shape in comp.render_shapes:
                for part in (shape.parts if hasattr(shape, "parts") else [shape]):
                    mat, tex = part.material, part.material.base_color_texture
                    if tex is None:
                        mat.base_color = (np.asarray(mat.base_color, np.float32) * scale).tolist()
                    else:
                        pixels = tex.download()
                        out = np.clip(pixels.astype(np.float32) * scale[:pixels.shape[-1]] + 0.5, 0, 255)
                        mat.base_color_texture = sapien.render.RenderTexture2D(
                            out.astype(pixels.dtype), tex.format, tex.mipmap_levels, srgb=tex.is_srgb)
                    n += 1
    return n


@register_env(MANISKILL_ID, max_episode_steps=MAX_EPISODE_STEPS)
class ShellGameTouchTask(BaseEnv):
    """The batched ManiSkill task; its defaults and its ``success`` and ``fail`` are in the
    module docstring, the task's facts in ``env.py:ShellGameTouchEnv``."""

    SUPPORTED_ROBOTS = ["panda", "panda_wristcam"]
    SUPPORTED_REWARD_MODES = ["normalized_dense", "dense", "sparse", "none"]
    agent: Panda | PandaWristCam

    BALL_RADIUS = 0.02
    MUG_SPACING = 0.2
    CENTRE_RANGE = 0.1
    HIDE_HEIGHT = 1000.0
    CUE_STEPS = 5
    GOAL_THRESH = 0.08
    STATIC_THRESH = 0.2
    MUG_YAW = np.pi / 2   # the handle points to +y (away from the camera's line of sight)

    def __init__(self, *args, robot_uids: str = "panda_wristcam", robot_init_qpos_noise: float = 0.02,
                 num_envs: int = 1, reconfiguration_freq: int | None = None, **kwargs) -> None:
        self.robot_init_qpos_noise = robot_init_qpos_noise
        kwargs.setdefault("sim_config", dict(sim_freq=100, control_freq=20))
        if kwargs.get("control_mode") is None:   # the 4-D end-effector controller, as TFP/ShellGameTouch-v0
            kwargs["control_mode"] = DEFAULT_CONTROL_MODE
        if reconfiguration_freq is None:
            # One CPU env rebuilds its scene at every reset: PhysX keeps per-scene state
            # (broadphase and contact-pair order) across a re-pose, so with a reused scene
            # an episode with contacts depends on the episodes before it (measured: the
            # same seed and actions diverge by 1e-4 rad within a few contact steps). A
            # rebuild costs ~0.08 s (``_clear`` runs ManiSkill's forced gc.collect, most of
            # the original's reset time, only now and then). Batched GPU envs keep one scene.
            reconfiguration_freq = 1 if num_envs == 1 else 0
        super().__init__(*args, robot_uids=robot_uids, num_envs=num_envs,
                         reconfiguration_freq=reconfiguration_freq, **kwargs)

    GC_EVERY = 20   # rebuilds between full garbage collections on CPU

    def _clear(self) -> None:
        """ManiSkill's scene teardown. On the CPU its forced full ``gc.collect()`` (there
        to free GPU memory; ~0.28 s, most of a rebuild) runs only every ``GC_EVERY``
        rebuilds: often enough that the old scenes' reference cycles are freed (memory
        stays flat over hundreds of resets), rarely enough to cost ~14 ms a reset."""
        self._clears = getattr(self, "_clears", 0) + 1
        if self.scene is None or self.scene.gpu_sim_enabled or self._clears % self.GC_EVERY == 0:
            super()._clear()
            return
        gc_collect, gc.collect = gc.collect, (lambda *a, **k: 0)
        try:
            super()._clear()
        finally:
            gc.collect = gc_collect

    # ------------------------------------------------------------------ scene
    @property
    def _default_sensor_configs(self):
        pose = sapien_utils.look_at(eye=[0.3, 0, 0.6], target=[-0.1, 0, 0.1])
        return [CameraConfig("base_camera", pose, 128, 128, np.pi / 2, 0.01, 100)]

    @property
    def _default_human_render_camera_configs(self):
        pose = sapien_utils.look_at([0.6, 0.7, 0.6], [0.0, 0.0, 0.15])
        return CameraConfig("render_camera", pose, 512, 512, 1, 0.01, 100)

    #: ``(scale, tilt_deg, tilt_azimuth_deg)`` of the light perturbation the next scene
    #: build uses (None: nominal); ``env.py`` sets it and asks for a rebuild when it changes
    light: tuple[float, float, float] | None = None
    #: RGB tints (each channel in [0, 1]) of the table's and the ground's textures the next
    #: scene build uses (the background perturbation; None: nominal); ``env.py`` sets it and
    #: asks for a rebuild when it changes (SAPIEN takes a new texture only at build time)
    background: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None
    KEY_LIGHT = (1.0, 1.0, -1.0)   # ManiSkill's default lighting: this key light, one from above, ambient 0.3

    def lighting(self) -> tuple[float, np.ndarray, float]:
        """(ambient level, key light direction (3,), colour scale) of the next scene build:
        ManiSkill's default lighting, with the light perturbation applied when ``light`` is
        set: every light's colour and the ambient scaled by ``scale``, the key light tilted
        by ``tilt_deg`` towards ``tilt_azimuth_deg`` (about its own direction)."""
        scale, tilt, azimuth = self.light if self.light is not None else (1.0, 0.0, 0.0)
        return 0.3 * scale, tilted(self.KEY_LIGHT, tilt, azimuth), scale

    def _load_lighting(self, options: dict) -> None:
        """ManiSkill's default lighting (``BaseEnv._load_lighting``) as :meth:`lighting` gives it."""
        ambient, key, scale = self.lighting()
        self.scene.set_ambient_light([ambient] * 3)
        self.scene.add_directional_light(key.tolist(), [scale] * 3, shadow=self.enable_shadow, shadow_scale=5,
                                         shadow_map_size=2048)
        self.scene.add_directional_light([0, 0, -1], [scale] * 3)

    def _load_agent(self, options: dict) -> None:
        super()._load_agent(options, sapien.Pose(p=[-0.615, 0, 0]))

    def _load_scene(self, options: dict) -> None:
        self.table_scene = TableSceneBuilder(self, robot_init_qpos_noise=self.robot_init_qpos_noise)
        self.table_scene.build()
        if self.background is not None:
            for actor, tint in zip((self.table_scene.table, self.table_scene.ground), self.background):
                tint_textures(actor, tint)
        self.mugs = []
        for side in ("left", "centre", "right"):
            builder = mug.mug_builder(self.scene, f"mug_{side}")
            builder.initial_pose = sapien.Pose(p=[0, 0, self.HIDE_HEIGHT])
            self.mugs.append(builder.build_kinematic(name=f"mug_{side}"))
        self.ball = actors.build_sphere(self.scene, radius=self.BALL_RADIUS, color=[1, 0, 0, 1], name="red_ball",
                                        body_type="kinematic", initial_pose=sapien.Pose(p=[0, 0, self.BALL_RADIUS]))

    # ---------------------------------------------------------------- episode
    def _initialize_episode(self, env_idx: torch.Tensor, options: dict) -> None:
        with torch.device(self.device):
            b = len(env_idx)
            self.table_scene.initialize(env_idx)
            rng = self._batched_episode_rng[env_idx]
            centre = torch.as_tensor(rng.uniform(-self.CENTRE_RANGE, self.CENTRE_RANGE, size=(2,)),
                                     dtype=torch.float32).reshape(b, 2)
            if options.get("layout_shift") is not None:   # the layout perturbation: the whole layout moved (m)
                centre = centre + torch.as_tensor(options["layout_shift"], dtype=torch.float32).reshape(1, 2)
            cup = torch.as_tensor(rng.randint(0, 3), dtype=torch.long).reshape(b)
            if options.get("ball_mug") is not None:   # analysis/tests: same episode, other answer
                cup = torch.full((b,), int(options["ball_mug"]), dtype=torch.long)
            noise = torch.as_tensor(rng.normal(0, self.robot_init_qpos_noise, size=(7,)),
                                    dtype=torch.float32).reshape(b, 7)
            if not hasattr(self, "oracle_info"):
                self.oracle_info = torch.zeros(self.num_envs, dtype=torch.long)
                self.mug_table_xyz = torch.zeros(self.num_envs, 3, 3)
            self.oracle_info[env_idx] = cup
            offsets = torch.tensor([-self.MUG_SPACING, 0.0, self.MUG_SPACING])
            xyz = torch.zeros(b, 3, 3)
            xyz[..., 0] = centre[:, None, 0]
            xyz[..., 1] = centre[:, None, 1] + offsets[None]
            xyz[..., 2] = mug.HEIGHT / 2
            self.mug_table_xyz[env_idx] = xyz
            ball = xyz[torch.arange(b), cup].clone()
            ball[:, 2] = self.BALL_RADIUS
            self.ball.set_pose(Pose.create_from_pq(p=ball))
            qpos = torch.as_tensor(REST_QPOS, dtype=torch.float32).repeat(b, 1)
            qpos[:, :7] += noise
            if options.get("arm_offset") is not None:     # the robot perturbation: start joints offset (rad)
                qpos[:, :7] += torch.as_tensor(options["arm_offset"], dtype=torch.float32).reshape(1, 7)
            self.agent.reset(qpos)
            self.agent.robot.set_root_pose(sapien.Pose([-0.615, 0, 0]))
            hidden = self._hidden_after_step()
            hidden[env_idx] = True          # a new episode starts with the cue
            self._place_mugs(hidden)

    def _steps(self) -> torch.Tensor:
        """(num_envs,) control steps elapsed in each env's episode."""
        return torch.as_tensor(self.elapsed_steps, device=self.device).reshape(-1).expand(self.num_envs)

    def _hidden_after_step(self) -> torch.Tensor:
        """(num_envs,) bool: the mugs are out once the step in progress ends (step number
        elapsed + 1 < ``CUE_STEPS``)."""
        return (self._steps() + 1 < self.CUE_STEPS).clone()

    def _place_mugs(self, hidden: torch.Tensor) -> None:
        """Every env's mugs on the table, or ``HIDE_HEIGHT`` above it where ``hidden`` (num_envs,)."""
        q = torch.tensor([np.cos(self.MUG_YAW / 2), 0.0, 0.0, np.sin(self.MUG_YAW / 2)],
                         dtype=torch.float32, device=self.device)
        lift = self.HIDE_HEIGHT * hidden.float()
        for i, m in enumerate(self.mugs):
            p = self.mug_table_xyz[:, i].clone()
            p[:, 2] += lift
            m.set_pose(Pose.create_from_pq(p=p, q=q.repeat(self.num_envs, 1)))

    def cue_visible(self) -> torch.Tensor:
        """(num_envs,) bool: the ball is visible (the mugs are out) at the current step."""
        return self._steps() < self.CUE_STEPS

    def _after_control_step(self) -> None:
        # the step being finished is number elapsed + 1: the mugs come down as step 5 ends,
        # so the observation returned by step 5 (and every later one) shows them covering
        if (self._steps() + 1 == self.CUE_STEPS).any():   # re-pose only when the cue ends
            self._place_mugs(self._hidden_after_step())
        if self.gpu_sim_enabled:
            self.scene._gpu_apply_all()

    # ------------------------------------------------------------- evaluation
    def correct_mug_pose(self) -> Pose:
        p = torch.stack([m.pose.p for m in self.mugs], 1)            # (B, 3, 3)
        q = torch.stack([m.pose.q for m in self.mugs], 1)
        idx = torch.arange(self.num_envs, device=self.device)
        return Pose.create_from_pq(p=p[idx, self.oracle_info], q=q[idx, self.oracle_info])

    def evaluate(self) -> dict[str, Any]:
        tcp = self.agent.tcp.pose.p
        mugs_p = torch.stack([m.pose.p for m in self.mugs], 1)
        dists = torch.linalg.norm(mugs_p - tcp[:, None], dim=-1)       # (B, 3)
        idx = torch.arange(self.num_envs, device=self.device)
        dist = dists[idx, self.oracle_info]
        covered = ~self.cue_visible()
        placed = (dist <= self.GOAL_THRESH) & covered
        static = self.agent.is_static(self.STATIC_THRESH)
        near_wrong = ((dists <= self.GOAL_THRESH) & covered[:, None]).clone()
        near_wrong[idx, self.oracle_info] = False
        near_wrong = near_wrong.any(-1)
        success = placed & static
        # fail: the episode ended at a wrong mug (only at its last step; see the module doc)
        fail = near_wrong & ~success & (self._steps() >= MAX_EPISODE_STEPS)
        return dict(success=success, fail=fail, is_obj_placed=placed, is_robot_static=static,
                    near_wrong_mug=near_wrong, tcp_to_goal_dist=dist, ball_hidden=covered,
                    oracle_info=self.oracle_info.clone())

    def _get_obs_extra(self, info: dict) -> dict[str, torch.Tensor]:
        """TCP pose always; mug poses (zeros while they are out of the scene) and the ball's
        position (zeros once it is covered) with its visibility flag. Never the oracle."""
        visible = self.cue_visible()
        mugs = torch.stack([m.pose.raw_pose for m in self.mugs], 1)    # (B, 3, 7)
        mugs = torch.where(visible[:, None, None], torch.zeros_like(mugs), mugs)
        ball = torch.where(visible[:, None], self.ball.pose.p, torch.zeros_like(self.ball.pose.p))
        return dict(tcp_pose=self.agent.tcp.pose.raw_pose, mug_poses=mugs.reshape(self.num_envs, 21),
                    ball_pos=ball, ball_visible=visible.float()[:, None])

    # ----------------------------------------------------------------- reward
    def compute_dense_reward(self, obs: Any, action: torch.Tensor, info: dict) -> torch.Tensor:
        """The original's: 0 during the cue; 1 - tanh(5 d) + (static terms once placed); 3 on success."""
        reach = 1 - torch.tanh(5.0 * info["tcp_to_goal_dist"])
        qvel = self.agent.robot.get_qvel()[..., :-2]
        static_reward = 1 - torch.tanh(5.0 * torch.linalg.norm(qvel, dim=1))
        placed = info["is_obj_placed"].float()
        reward = reach + static_reward * placed + info["is_robot_static"].float() * placed
        reward = reward * info["ball_hidden"].float()
        return torch.where(info["success"], torch.full_like(reward, 3.0), reward)

    def compute_sparse_reward(self, obs: Any, action: torch.Tensor, info: dict) -> torch.Tensor:
        """1 on success, else 0 (ManiSkill's default would also give -1 on ``fail``)."""
        return info["success"].float()

    def compute_normalized_dense_reward(self, obs: Any, action: torch.Tensor, info: dict) -> torch.Tensor:
        return self.compute_dense_reward(obs=obs, action=action, info=info) / 3.0

