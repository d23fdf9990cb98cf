"""TFP/ShellGameTouch-v0 as a standard single-env Gymnasium env with numpy observations.

It owns one ManiSkill ``ShellGameTouchTask`` (``task.py``; ``num_envs=1``, CPU PhysX by
default). By default every reset rebuilds the PhysX/SAPIEN scene
(``rebuild_on_reset=True``, ManiSkill's ``reconfiguration_freq=1``);
``rebuild_on_reset=False`` only re-poses the objects (see ``ShellGameConfig``). The
task's facts are in the ``ShellGameTouchEnv`` docstring below (``tfp-bench describe
TFP/ShellGameTouch-v0`` prints it).

Batched / GPU: ``import tfp_bench.envs.shell_game.task`` registers the ManiSkill task as
``TFP-ShellGameTouch-v0`` for ``gym.make("TFP-ShellGameTouch-v0", num_envs=N,
sim_backend="physx_cuda")``. It is written batched like every ManiSkill task (batched envs
keep one scene instead of rebuilding it); it has not been run on a GPU here.

Vulkan: SAPIEN needs a Vulkan device even for state observations. Without one the
constructor raises a RuntimeError that says so and how to install Mesa lavapipe
(``vulkan.py``), instead of a SAPIEN traceback; ``tfp-bench doctor`` checks it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from gymnasium import spaces

from ..base import TaskEnv
from ..inputs import is_int
from ..perturbation import EpisodePerturbation
from ..perturbation.spec import recolour
from ..registry import SIMULATORS
from ..spaces import validate_box_action
from .defaults import CONTROL_MODES, DEFAULT_CONTROL_MODE, INSTRUCTION, REST_QPOS
from .vulkan import require_vulkan

OBS_MODES: tuple[str, ...] = SIMULATORS["maniskill"].obs_modes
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
            ``False`` a reset only re-poses objects (several times faster per reset;
            timings in benchmarks/README.md), but PhysX keeps per-scene state, so an
            episode with contacts then depends on the episodes before it: the same seed
            no longer gives the same episode (see ``ShellGameTouchEnv``).
    """

    control_mode: str = DEFAULT_CONTROL_MODE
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
            raise ValueError(f"ShellGameTouch runs at 20 Hz (control_dt 0.05), got control_dt={self.control_dt!r}")
        if not isinstance(self.rebuild_on_reset, (bool, np.bool_)):
            raise ValueError(f"rebuild_on_reset must be True or False, got {self.rebuild_on_reset!r}")


def _box(shape: tuple[int, ...], low: float = -np.inf, high: float = np.inf) -> spaces.Box:
    return spaces.Box(low, high, shape=shape, dtype=np.float32)


class ShellGameTouchEnv(TaskEnv):
    """MIKASA-Robo's ShellGameTouch protocol on ManiSkill3 (``task.py``), one env, numpy I/O.

    **Task Description:** a red ball (radius 0.02 m) lies on the table under one of three
    identical upside-down mugs standing 0.2 m apart along y. For the first 5 control steps
    (0-4) the mugs are out of the scene (lifted 1000 m, as the original does) and the ball
    is visible; from step 5 they stand over it. Instruction: "touch the mug that hides the
    red ball". The robot must touch the mug that hides the ball: bring its tool-centre
    point (TCP) within 0.08 m of that mug's origin and hold still. Robot: a Panda (base at
    (-0.615, 0, 0), rest joints [0, 0, 0, -2pi/3, 0, 2pi/3, pi/4, 0.04, 0.04]) with a base
    camera and, with the default ``robot_uids="panda_wristcam"``, a hand camera (each
    128 x 128, fov 90 deg; ``robot_uids="panda"`` has the base camera only). 20 Hz control,
    100 Hz physics; 90 steps (4.5 s).

    **Randomizations:** the cluster centre's xy ~ U([-0.1, 0.1]^2); the mug with the ball
    ~ U{0, 1, 2}; the Panda's rest joints + N(0, 0.02).

    **Success Conditions:** at step 5 or later, the TCP within 0.08 m of the correct mug's
    origin and every arm joint speed <= 0.2 rad/s. Success ends the episode
    (``terminated``); otherwise it is truncated at 90 steps (the Gymnasium time limit of
    the registration). **Fail** (``info["fail"]``, ManiSkill's ``fail``): the episode
    ended at a wrong mug, i.e. at step 90 without success and with the TCP within
    0.08 m of a mug that does not hide the ball (the ``Target`` failure). It is only ever
    true at step 90, so it ends no episode early (that step is then ``terminated`` as
    well as truncated) and changes no reward; passing a wrong mug, or resting at one and
    moving on, is not a fail.

    **Memory Requirement:** after step 5 nothing observable says which mug hides the
    ball: the mugs are identical kinematic bodies (the ball cannot nudge them), the ball
    is inside a closed mug, and the state observation masks the ball's position. Only the
    privileged ``info["oracle_info"]`` knows it; the agent must remember it from the
    first 5 steps.

    Differences from the original, each deliberate: the mug is built from primitives
    (``mug.py``) instead of YCB ``025_mug``, so nothing is downloaded; mugs and ball are
    kinematic. The original's mugs are dynamic: lifted 1000 m they fall during the cue,
    come back with that velocity and slide by up to 8 cm, the one over the ball differently
    from the others, which shows the answer (measured with
    ``benchmarks/mikasa_crosscheck.py``, see benchmarks/README.md).

    Reset rebuilds the scene by default (``ShellGameConfig.rebuild_on_reset``). With the
    scene reused and only re-posed, PhysX keeps per-scene state (broadphase and
    contact-pair order) across resets, and an episode in which the hand touches the table
    or a mug diverged (1e-4 rad within a few contact steps, then further) from the same
    seed and actions run on a fresh scene. Rebuilding makes every episode independent of
    the ones before it (``tests/test_shell_game.py``
    ``test_same_seed_same_episode_whatever_ran_before`` fails without it), which
    evaluation needs: results must not depend on the order a worker runs its seeds in.
    Reset option ``ball_mug`` (analysis only): see :meth:`reset`.

    Observation (a ``spaces.Dict``; ``instruction`` in every mode, a ``spaces.Text`` by
    default, or token ids or left out with ``instruction="tokens"`` / ``"none"``, as on
    the A1 tasks: see ``A1TaskEnv`` and ``envs/spaces.py``):
      - ``state``: ``proprio`` (18,) Panda qpos (9) and qvel (9); ``tcp_pose`` (7,)
        position and wxyz quaternion; ``mugs`` (3, 7) the three mug poses (zeros while
        they are out of the scene, steps 0-4); ``ball`` (3,) the ball's position while it
        is visible, zeros after; ``ball_visible`` (1,) 1.0 while the ball is visible.
      - ``rgb``: ``proprio``, ``tcp_pose``, ``base_rgb`` and ``hand_rgb`` (128, 128, 3)
        uint8.
      - ``state+rgb``: both.

    Action (4,) with the default controller ``pd_ee_target_delta_pos``: a TCP position
    target step of up to 0.1 m per control step along each axis, normalised to [-1, 1],
    plus the gripper in [-1, 1] (1 = open); other Panda controllers via ``control_mode=``
    (``CONTROL_MODES``). Out-of-bounds actions are clipped; wrong shapes, dtypes or
    non-finite values raise ValueError, as on the A1 tasks.

    Reward (``reward_mode``): ``normalized_dense`` (default), MIKASA's dense reward / 3;
    ``dense``; ``sparse`` (see ``ShellGameConfig``).

    ``info`` (privileged, never observed): ``oracle_info`` (the ball's mug: 0 left,
    1 centre, 2 right, -y to +y), ``ball_hidden``, ``touched`` (TCP within 0.08 m of the
    correct mug after the cue), ``near_wrong_mug``, ``robot_static``,
    ``tcp_to_goal_dist``, ``elapsed_steps``, ``fail`` (see Success Conditions), and as on
    the A1 tasks ``success``, ``stage`` (0 cue, 1 search, 2 touched; ``stage_name``) and
    ``failure_tag`` (None on success; Target - ended within 0.08 m of a wrong mug; Exec -
    anywhere else). With ``info="numeric"`` (as on the A1 tasks) ``failure_tag`` is a code
    (Target 2, Exec 3, -1 on success) and ``stage_name`` is left out (it is
    ``STAGES[stage]``); every other value is already a number.

    Expert (``expert.py``, privileged): holds still through the cue, moves to an
    answer-independent hover point over the cluster, and only from step 16 on (after any
    chunk planned while the ball was visible has ended) moves to the correct mug.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}
    valid_options = ("ball_mug",)
    n_joints = 7   # ARM_JOINTS
    static_camera = "base_rgb"
    episode_seed_end = 2**31 - 1

    def __init__(self, obs_mode: str = "state", render_mode: str | None = None, instruction: str = "text",
                 info: str = "readable", perturbation: Any = None, **config: Any) -> None:
        self._init_contract(instruction, info)
        if obs_mode not in OBS_MODES:
            raise ValueError(f"unknown obs_mode {obs_mode!r}; valid obs modes: {', '.join(OBS_MODES)}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"unknown render_mode {render_mode!r}; valid: None, 'rgb_array'")
        self.config = ShellGameConfig(**config)
        self.obs_mode, self.render_mode = obs_mode, render_mode
        require_vulkan()
        from .task import ShellGameTouchTask  # imports ManiSkill (the maniskill extra)

        self._init_perturbation(perturbation)
        self._camera_pose: np.ndarray | None = None
        self._kinematics: tuple | None = None   # (pinocchio model, TCP link index, arm joint limits)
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
        self.observation_space = spaces.Dict(self._add_instruction_space(obs))
        self._last_info: dict[str, Any] = {}

    # ------------------------------------------------------------------ API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Options: ``ball_mug`` (an integer 0, 1 or 2) puts the ball under that mug and leaves
        every other draw of the seed unchanged (for analysis; evaluation never sets it).
        ``seed`` is None or an integer in [0, 2**32), as on every tfp-bench env."""
        # Seeds and options follow the rule of every tfp-bench env (``envs/base.py``),
        # checked before any work.
        seed, options, perturbation = self._begin_reset(seed, options)
        mug = options.get("ball_mug")
        if mug is not None and not (is_int(mug) and 0 <= mug <= 2):
            raise ValueError(f"reset option ball_mug must be an integer 0, 1 or 2 (left, centre, right), "
                             f"got {mug!r}")
        seed = self._seed_episode(seed)
        pert = self._draw_perturbation(perturbation, seed)
        # the hooks below write the episode's task options, lights, textures and camera orbit
        self._task_options: dict[str, Any] = dict(options)
        self._light: tuple[float, float, float] | None = None
        self._background: tuple | None = None
        self._orbit: EpisodePerturbation | None = None
        self._apply_perturbation(pert)
        task_options, light, background = self._task_options, self._light, self._background
        if light != self.task.light:   # lights are built with the scene: a change rebuilds it
            self.task.light = light
            task_options["reconfigure"] = True
        if light is not None:
            ambient, key, _ = self.task.lighting()
            pert.record({"ambient": round(ambient, 6), "key_light_direction": key.round(6).tolist()})
        if background != self.task.background:   # textures are taken at build time: a change rebuilds the scene
            self.task.background = background
            task_options["reconfigure"] = True
        raw, info = self.task.reset(seed=int(seed), options=task_options)
        if self._orbit is not None and self._pose_camera(self._orbit):
            raw = self.task.get_obs()   # ManiSkill's reset puts the sensors back; the first frame again, orbited
        info = self._info(info)
        self._last_info = info
        return self._observation(raw), self._reset_info(info)

    # -------------------------------------------------------- perturbation hooks
    def task_instruction(self) -> str:
        return INSTRUCTION

    def _perturb_layout(self, p: EpisodePerturbation) -> None:
        """The three mugs and the ball moved together (the task's ``layout_shift`` option)."""
        self._task_options["layout_shift"] = p.params["shift"]

    def _perturb_robot(self, p: EpisodePerturbation) -> None:
        """The Panda's start joints offset (the task's ``arm_offset`` option)."""
        self._task_options["arm_offset"] = self._arm_offset(p)

    def _perturb_light(self, p: EpisodePerturbation) -> None:
        """The lights scaled and the key light tilted (built with the scene: a change rebuilds it)."""
        self._light = (float(p.params["scale"]), float(p.params["tilt_deg"]), float(p.params["tilt_azimuth_deg"]))

    def _perturb_background(self, p: EpisodePerturbation) -> None:
        """The table's and the ground's textures tinted: a colour that far from white
        (taken at build time: a change rebuilds the scene)."""
        self._background = tuple(tuple(float(c) for c in recolour(np.ones(3), p.params["magnitude"], d).round(6))
                                 for d in p.params["directions"])
        p.record({"colours": [list(t) for t in self._background]})

    def _perturb_camera(self, p: EpisodePerturbation) -> None:
        """The static camera orbited, after ManiSkill's reset (:meth:`_pose_camera`)."""
        self._orbit = p

    def _arm_offset(self, pert: EpisodePerturbation) -> list[float]:
        """The robot dimension's offset (7,) of the arm's start joints from the rest pose:
        the drawn radius along the drawn direction, else the other way, then half as far
        (``EpisodePerturbation.robot_start``), until the joints are inside the Panda's
        limits and the TCP, by forward kinematics, at least ``START_CLEARANCE`` above the
        table. ManiSkill's small start noise is added on top, as in a clean episode."""
        robot = self.task.agent.robot
        if self._kinematics is None:
            links = [link.name for link in robot.get_links()]
            self._kinematics = (robot.create_pinocchio_model(), links.index(self.task.agent.tcp.name),
                                _np(robot.get_qlimits())[0][:ARM_JOINTS])
        model, tcp, limits = self._kinematics
        q0 = REST_QPOS[:ARM_JOINTS].astype(np.float64)

        def feasible(q: np.ndarray) -> bool:
            full = REST_QPOS.astype(np.float64).copy()
            full[:ARM_JOINTS] = q
            model.compute_forward_kinematics(full)
            inside = bool((q > limits[:, 0]).all() and (q < limits[:, 1]).all())
            return inside and float(model.get_link_pose(tcp).p[2]) > START_CLEARANCE

        return (pert.robot_start(q0, feasible) - q0).tolist()

    def _pose_camera(self, pert: EpisodePerturbation) -> bool:
        """Under the camera dimension, the static camera orbited (after ManiSkill's reset,
        which puts it back at its nominal pose); whether it was."""
        if "base_rgb" not in self.cameras or pert.dim != "camera":
            return False
        import sapien

        from .camera_pose import orbit

        cam = self.task.scene.sensors["base_camera"].camera
        if self._camera_pose is None:
            self._camera_pose = cam.get_local_pose().raw_pose[0].cpu().numpy().astype(np.float64)
        pose = orbit(self._camera_pose, pert.params)
        pert.record({"camera_pos": pose[:3].round(4).tolist()})
        cam.set_local_pose(sapien.Pose(p=pose[:3].tolist(), q=pose[3:].tolist()))
        return True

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

    def ball_position(self) -> np.ndarray:
        """(3,) the ball's position (also while a mug covers it). Privileged."""
        return _np(self.task.ball.pose.p[0]).astype(np.float64)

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
        return self._finish_observation(out)   # the noise dimension corrupts the static camera only

    def _info(self, raw: dict) -> dict[str, Any]:
        success = bool(_scalar(raw["success"]))
        hidden = bool(_scalar(raw["ball_hidden"]))
        touched = bool(_scalar(raw["is_obj_placed"]))
        wrong = bool(_scalar(raw["near_wrong_mug"]))
        stage = 2 if success else int(hidden)
        tag = None if success else ("Target" if wrong else "Exec")
        info = {"success": success, "fail": bool(_scalar(raw["fail"])), "stage": stage, "stage_name": STAGES[stage],
                "oracle_info": int(_scalar(raw["oracle_info"])), "ball_hidden": hidden, "touched": touched,
                "near_wrong_mug": wrong, "robot_static": bool(_scalar(raw["is_robot_static"])),
                "tcp_to_goal_dist": float(_scalar(raw["tcp_to_goal_dist"])),
                "elapsed_steps": int(_scalar(raw["elapsed_steps"])), "failure_tag": tag}
        return self._info_form(info)

    def _numeric_info(self, info: dict[str, Any]) -> dict[str, Any]:
        del info["stage_name"]   # it is STAGES[stage]
        return info


#: the dimensions ShellGameTouch takes (those it has a ``_perturb_<dim>`` hook for): all
#: seven. ``light`` scales the ambient and both
#: directional lights and tilts the key light (``ShellGameTouchTask._load_lighting``; the
#: minimal shader the cameras use shades with them); ``background`` multiplies the table's
#: and the ground's textures by a colour at the drawn RGB distance from white
#: (``task.tint_textures``, at scene build: SAPIEN 3.0 ignores a run-time texture or
#: colour edit); ``robot`` offsets the Panda's start joints, ``layout`` moves the three
#: mugs and the ball together (the task's episode options ``arm_offset`` and ``layout_shift``)
PERTURBATIONS: tuple[str, ...] = ShellGameTouchEnv.perturbation_dims()
ARM_JOINTS = ShellGameTouchEnv.n_joints
#: the robot dimension keeps the TCP this high above the table at the start (m), above
#: the lifted mugs' table positions and the ball
START_CLEARANCE = 0.15


def _check_perturbation(p: Any) -> Any:
    """``p``, or ValueError when ShellGameTouch has no hook for its dimension (one added to
    ``perturbation.spec`` without a ``_perturb_<dim>`` here); ``TaskEnv.check_perturbation``."""
    return ShellGameTouchEnv.check_perturbation(p)


def _np(x: Any) -> np.ndarray:
    return x.detach().cpu().numpy() if hasattr(x, "detach") else np.asarray(x)


def _scalar(x: Any):
    return _np(x).reshape(-1)[0]
