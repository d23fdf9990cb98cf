"""Shared machinery of the simulated A1 tasks: model build, control loop, action
validation, observation modes, rendering and physics-failure handling.

A task subclasses :class:`A1TaskEnv` and fills in the scene it adds, how an episode is
initialised, what of its objects is visible, and how success is evaluated.

Order of work inside :meth:`A1TaskEnv.step` (fixed, relied on by the tasks):
  1. validate and clip the action, write actuator targets (``ee_delta``: move the TCP
     target and solve IK for it, ``ee_control.py``);
  2. run ``n_substeps`` physics steps (``control_dt / physics_dt``);
  3. if the physics diverged: restore the last good state, truncate, flag it in ``info``;
  4. the task updates its privileged bookkeeping (:meth:`_after_step`: events, stage);
  5. build the observation and ``info``.
"""

from __future__ import annotations

import atexit
import math
import os
import weakref
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
from gymnasium import spaces

from .. import rendering  # noqa: F401  (sets MUJOCO_GL before mujoco loads)
from ..rendering import claim_gl_context
from ..base import TaskEnv
from ..inputs import is_int
from ..perturbation import EpisodePerturbation
from ..perturbation.mujoco_edits import ModelEdits
from ..registry import SIMULATORS
from ..spaces import check_choice, encode_events, validate_box_action
from .arm import ARM_JOINT_LIMITS, FINGER_TRAVEL
from .ee_control import CONTROL_MODES, EEController, ee_action_space, tcp_yaw
from .scene import FRONT_CAMERA_TARGET, HOME_QPOS, build_scene_xml

OBS_MODES: tuple[str, ...] = SIMULATORS["mujoco"].obs_modes
CAMERAS: tuple[str, ...] = ("front", "wrist")
N_ARM: int = 6
TABLE_CLEARANCE = 0.05  # lowest TCP height (m) a perturbed start pose may have
ACTION_DIM: int = N_ARM + 1
PROPRIO_DIM: int = N_ARM + 1
#: size of the ``tcp_pose`` observation: position (3) and yaw (1)
TCP_POSE_DIM: int = 4


MAX_CONTROL_DT: float = 1.0     # s; the tasks run at 0.05
MIN_PHYSICS_DT: float = 1e-4    # s; the tasks run at 0.0025


def _check_real(name: str, value: Any, what: str) -> None:
    """ValueError unless ``value`` is a finite real number (not a bool, str or None)."""
    if (isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating))
            or not (is_int(value) or math.isfinite(value))):
        raise ValueError(f"{name} must be a finite number {what}, got {value!r}")


_LIVE_ENVS: "weakref.WeakSet[A1TaskEnv]" = weakref.WeakSet()
_EXIT_HOOK = False


def _close_renderers() -> None:
    # GL contexts must be freed before MuJoCo tears EGL down at exit, or their finalisers
    # print errors. Registered after the first renderer exists, i.e. after mujoco's own
    # GL module registered its exit hook, so (exit hooks run last-in first-out) this runs
    # before it.
    for env in list(_LIVE_ENVS):
        env.close()


@dataclass(frozen=True)
class A1EnvConfig:
    """Simulation settings shared by the A1 tasks.

    Attributes:
        control_dt: seconds per env step (20 Hz by default), a finite number in (0, 1].
        physics_dt: MuJoCo timestep, a finite number in [1e-4, control_dt];
            ``control_dt`` must be a whole multiple of it.
        image_size: (height, width) of each camera image in the rgb modes, integers in
            [16, 1024].
        home_noise: half-width (rad) of the uniform noise on the arm's home joints,
            drawn at reset and by the experts when they return home, so a start pose
            and an end pose come from the same distribution.
        home_tolerance: largest joint error (rad) for the arm to count as at home.
        settle_steps: control steps simulated at reset so objects come to rest.
    """

    control_dt: float = 0.05
    physics_dt: float = 0.0025
    image_size: tuple[int, int] = (128, 128)
    home_noise: float = 0.02
    home_tolerance: float = 0.1
    settle_steps: int = 10

    def __post_init__(self) -> None:
        # Types and bounds first, so that no bad value reaches round(), MuJoCo or a
        # reset that would run for hours (control_dt=1e6 s, physics_dt=1e-9 s).
        _check_real("control_dt", self.control_dt, f"of seconds in (0, {MAX_CONTROL_DT:g}]")
        if not 0 < self.control_dt <= MAX_CONTROL_DT:
            raise ValueError(f"control_dt must be in (0, {MAX_CONTROL_DT:g}] seconds, got {self.control_dt!r}")
        _check_real("physics_dt", self.physics_dt, f"of seconds in [{MIN_PHYSICS_DT:g}, control_dt]")
        if not MIN_PHYSICS_DT <= self.physics_dt <= self.control_dt:
            raise ValueError(f"physics_dt must be in [{MIN_PHYSICS_DT:g}, control_dt={self.control_dt!r}] "
                             f"seconds, got {self.physics_dt!r}")
        ratio = self.control_dt / self.physics_dt
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise ValueError(f"control_dt ({self.control_dt}) must be a whole multiple of "
                             f"physics_dt ({self.physics_dt}); the ratio is {ratio:.6g}")
        size = self.image_size
        if (isinstance(size, (str, bytes)) or not isinstance(size, (tuple, list, np.ndarray)) or len(size) != 2
                or not all(is_int(s) and 16 <= s <= 1024 for s in size)):
            raise ValueError(f"image_size must be (height, width) integers in [16, 1024], got {size!r}")
        object.__setattr__(self, "image_size", (int(size[0]), int(size[1])))
        _check_real("home_noise", self.home_noise, "of radians")
        _check_real("home_tolerance", self.home_tolerance, "of radians")
        if not is_int(self.settle_steps) or self.settle_steps < 0:
            raise ValueError(f"settle_steps must be an integer >= 0, got {self.settle_steps!r}")
        if self.home_noise < 0 or self.home_tolerance <= self.home_noise:
            raise ValueError(f"need 0 <= home_noise < home_tolerance, got home_noise={self.home_noise}, "
                             f"home_tolerance={self.home_tolerance}")

    @property
    def n_substeps(self) -> int:
        return int(round(self.control_dt / self.physics_dt))


class A1TaskEnv(TaskEnv):
    """Base class of the A1 tasks (Gymnasium 1.x API): what every A1 task shares.

    Robot: a Galaxea-A1-like 6-joint arm built from primitives with the vendor URDF's
    joint frames, limits, efforts and masses (``arm.py``), a two-finger parallel gripper
    (0-30 mm per finger), driven by position actuators; a static ``front`` camera
    (``scene.py``) and a 100 deg ``wrist`` camera (``arm.py``).

    Timing: control at 20 Hz (``control_dt = 0.05`` s), physics ``physics_dt = 0.0025`` s
    (20 substeps per control step). Both are constructor arguments; ``control_dt`` must be
    in (0, 1] s, ``physics_dt`` in [1e-4 s, ``control_dt``] and ``control_dt`` a whole
    multiple of ``physics_dt`` (ValueError otherwise, naming the argument). ``reset`` takes
    a seed in [0, 2**32) or None and options as a dict or None (``envs/inputs.py``; a
    ValueError otherwise, before any work). A reset puts the arm at home plus uniform
    joint noise (``A1EnvConfig.home_noise``; in ``ee_delta`` mode the same draws give a
    home TCP pose instead, see ``ee_control.py``), lets the task place its objects, then
    simulates ``settle_steps`` control steps so the objects come to rest (the same seed
    gives the same object layout in both control modes).

    Action: the ``control_mode`` constructor argument picks the interface (None: the
    task's ``default_control_mode``; ``joint_pos`` for the v0 ids, ``ee_delta`` for v1).
    ``joint_pos``: (7,) float, absolute joint-position targets for the six arm joints
    (radians, within the joint limits) and a gripper command in [0, 1] (0 = fully open,
    30 mm per finger; 1 = fully closed). ``ee_delta``: (5,) float in [-1, 1], a TCP
    position delta (x, y, z; 1 = 2 cm per step), a yaw delta (1 = 0.1 rad per step) and
    an absolute gripper command (-1 = fully open, +1 = fully closed) for a TCP target that
    the env keeps pointing down inside a workspace and follows with IK at control rate
    (``ee_control.py`` states the workspace and solver); at reset the target starts at
    a drawn home pose. In both, values outside the
    bounds are clipped to them; an action of the wrong shape or dtype, or with NaN/inf,
    raises ValueError naming the action space. ``action_kind`` is ``joint_position`` or
    ``delta`` accordingly. The observation is the same in both modes, except for
    ``tcp_command`` (``ee_delta`` only).

    Observation (dict; ``obs_mode`` is ``state``, ``rgb`` or ``state+rgb``):
        ``proprio`` (7,): arm joint positions (6) and mean finger opening in metres (1).
        Joint velocities are left out on purpose: an arm settling after reset moves at a
        different (tiny) speed than one at rest after finishing, a cue that would tell
        "not started" from "done".
        ``tcp_pose`` (4,), tasks with ``observe_tcp`` (the v1 ids), every mode: the
        measured TCP position (3, m, world frame) and its yaw (1, rad, ``tcp_yaw``), as
        ManiSkill's agents observe ``tcp_pose``. A function of the joints above (their
        forward kinematics), so it adds no information, only an easier form of it.
        ``tcp_command`` (4,), the same tasks in ``ee_delta`` mode: the commanded TCP target the
        actions move (position (3) and yaw (1)), which the arm follows with a lag of a
        few steps; a delta action moves this, not the measured pose. At rest the two
        agree (to gravity and IK tolerance), so it carries nothing the arm's pose does
        not.
        ``objects`` (N_obj, 8), state modes: per visible object position (3), quaternion
        (w, x, y, z) (4) and a visibility flag (1); occluded rows are zero.
        ``fixtures`` (N_fix, 4), state modes: fixture position (3) and yaw (1).
        ``front_rgb``, ``wrist_rgb`` (H, W, 3) uint8, rgb modes (128 x 128 by default,
        ``image_size=(H, W)``).
        ``instruction``: the task's language instruction (every mode), in the form the
        ``instruction`` constructor argument picks (``envs/spaces.py``): ``"text"``
        (default) a ``gymnasium.spaces.Text`` string; ``"tokens"`` the same words as
        int64 ids in a ``Box(0, len(INSTRUCTION_VOCAB), (INSTRUCTION_TOKENS,))`` (24), word ``w`` as
        ``INSTRUCTION_VOCAB.index(w) + 1``, padded with 0 (``decode_instruction``
        reverses it), for clients without Text support such as
        ``gymnasium.wrappers.FlattenObservation``; ``"none"`` leaves the entry out.
    No step counter, stage, count or velocity is observed.

    Vector envs: ``gym.make_vec(id, num_envs=N)`` works with ``vectorization_mode`` sync
    and async. The instruction space is :class:`~tfp_bench.envs.spaces.InstructionText`,
    which makes Gymnasium 1.4's async mode with shared memory (its default) return the
    real strings, where a plain ``spaces.Text`` comes back as strings of 'a';
    ``vector_kwargs={"shared_memory": False}`` needs no such help.

    Perturbations: ``perturbation="dim:level"`` (``reset(options={"perturbation": ...})``
    for one episode) applies one of LIBERO-plus's seven dimensions, drawn from the episode
    seed in physical units, reported in ``info["perturbation"]`` on reset
    (``envs/perturbation``, docs/perturbations.md).

    Reward: 1.0 on every step where the task's success condition holds, else 0.0.
    Episodes never terminate early (``terminated`` is always False): they end at the
    registered time limit and success is read at the last step. If the physics diverges
    (MuJoCo's bad-acceleration warning, a non-finite state, or a speed above 1e3), the step
    restores the last good state and truncates, with ``info["physics_unstable"] = True``.

    ``info`` (privileged ground truth, only here, never in the observation): the task's
    ``success``, ``stage``, ``events``, ``object_poses`` and ``failure_tag`` (Stage,
    Repeat, Target or Exec, or None on success; each task's docstring says what they mean
    there), plus ``physics_unstable``, ``elapsed_steps`` and ``arm_at_home``. The
    ``info`` constructor argument picks their form: ``"readable"`` (default; strings,
    lists, dicts, None as above) or ``"numeric"``, where every value is a number or a
    fixed-shape numeric array so that batched wrappers can stack it (TorchRL's
    ``GymEnv("tfp_bench:" + id, num_envs=N, instruction="tokens", info="numeric")``; its
    info reader takes no strings, lists, dicts or None; see docs/tasks.md): ``events``
    becomes a bool flag per name of the task's ``event_names`` (which happened at this
    step), ``failure_tag`` the tag's index in ``FAILURE_TAGS`` (Stage 0, Repeat 1,
    Target 2, Exec 3) or -1 on success (``failure_tag_name`` decodes either form), and
    each task's docstring gives the form of its other structured keys. The values mean
    the same in both forms and stay in ``info``.

    Scripted experts: ``envs/<task>_expert.py`` on the shared motion planner of
    ``expert.py`` (privileged state, damped-least-squares IK, straight Cartesian segments
    with minimum-jerk timing, seeded speed and pause variation).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    #: number of rows of the ``objects`` and ``fixtures`` observations.
    n_objects: int = 0
    n_fixtures: int = 0
    #: reset options a task accepts (besides none).
    valid_options: tuple[str, ...] = ()
    #: every event name ``info["events"]`` can hold; the numeric info flags them in this order.
    event_names: tuple[str, ...] = ()
    #: the action interface when ``control_mode`` is None (one of ``CONTROL_MODES``).
    default_control_mode: str = "joint_pos"
    #: observe ``tcp_pose`` (the v1 tasks; v0's observation stays as its entries saw it).
    observe_tcp: bool = False
    #: with ``observe_tcp``, also observe ``tcp_command`` in ``ee_delta`` mode (v1; the v2
    #: tasks do not: command minus measured pose is the tracking error joint friction
    #: leaves after any motion, which tells a start from an end, ``analysis/tells.py``)
    observe_command: bool = True
    #: the start's gripper command is drawn uniform in [0, start_grip_max] (0 fully open)
    #: where the task's "gripper open" success condition accepts that range (v2); 0: open
    start_grip_max: float = 0.0
    n_joints = N_ARM

    def __init__(self, obs_mode: str = "state", render_mode: str | None = None,
                 image_size: tuple[int, int] = (128, 128), physics_dt: float = 0.0025,
                 control_dt: float = 0.05, instruction: str = "text", info: str = "readable",
                 control_mode: str | None = None, perturbation: Any = None) -> None:
        self._init_contract(instruction, info)
        self.control_mode = check_choice("control_mode", self.default_control_mode if control_mode is None
                                         else control_mode, CONTROL_MODES)
        if obs_mode not in OBS_MODES:
            raise ValueError(f"unknown obs_mode {obs_mode!r}; valid obs modes: {', '.join(OBS_MODES)}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"unknown render_mode {render_mode!r}; valid: None, "
                             f"{', '.join(self.metadata['render_modes'])}")
        self.config = A1EnvConfig(control_dt=control_dt, physics_dt=physics_dt, image_size=image_size)
        self.obs_mode = obs_mode
        self.render_mode = render_mode
        xml = build_scene_xml(self._task_xml(), physics_dt=self.config.physics_dt, image_size=self.config.image_size,
                              task_assets=self._task_assets())
        self.model = mujoco.MjModel.from_xml_string(xml)
        self.data = mujoco.MjData(self.model)
        self._arm_qadr = np.array([self.model.jnt_qposadr[self._jid(f"arm_joint{i + 1}")] for i in range(N_ARM)])
        self._arm_vadr = np.array([self.model.jnt_dofadr[self._jid(f"arm_joint{i + 1}")] for i in range(N_ARM)])
        self._finger_qadr = np.array([self.model.jnt_qposadr[self._jid(f"finger_{s}_joint")]
                                      for s in ("left", "right")])
        self._pad_geoms = (self._gid("finger_left_pad"), self._gid("finger_right_pad"))
        self._tcp_site = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, "tcp")
        self._renderer: mujoco.Renderer | None = None
        self._good_qpos = self.data.qpos.copy()
        self._good_qvel = self.data.qvel.copy()
        self._task_text = ""
        self.home_qpos = HOME_QPOS.copy()
        self._elapsed = 0

        #: the ``ee_delta`` controller (TCP target + IK), None in ``joint_pos`` mode
        self.ee_controller: EEController | None = None
        if self.control_mode == "ee_delta":
            self.ee_controller = EEController(self.model)
            self.action_space = ee_action_space()
        else:
            low = np.concatenate([ARM_JOINT_LIMITS[:, 0], [0.0]]).astype(np.float32)
            high = np.concatenate([ARM_JOINT_LIMITS[:, 1], [1.0]]).astype(np.float32)
            self.action_space = spaces.Box(low=low, high=high, dtype=np.float32)
        self.observation_space = self._make_observation_space()
        self._init_perturbation(perturbation)
        self._edits: ModelEdits | None = None

    # ----------------------------------------------------------------- task hooks
    def _task_xml(self) -> str:
        raise NotImplementedError

    def _task_assets(self) -> str:
        return ""

    def _init_episode(self, rng: np.random.Generator, options: dict[str, Any]) -> str:
        """Place the task's objects for a new episode; return the instruction."""
        raise NotImplementedError

    def _object_rows(self) -> np.ndarray:
        """(n_objects, 8) visible-object rows, occluded ones zero (see class doc)."""
        raise NotImplementedError

    def _fixture_rows(self) -> np.ndarray:
        """(n_fixtures, 4) fixture position and yaw."""
        raise NotImplementedError

    def _shift_layout(self, shift: np.ndarray) -> None:
        """Move every task body (objects, pads, bins) by ``shift`` (2,) metres, and the
        task's own record of where they are (the ``layout`` perturbation). A task that
        cannot be shifted leaves this raising."""
        raise NotImplementedError

    # ------------------------------------------------------- perturbation hooks
    @classmethod
    def perturbation_dims(cls) -> tuple[str, ...]:
        """The dimensions of :class:`TaskEnv`'s hooks, less ``layout`` where the task does
        not implement :meth:`_shift_layout`."""
        dims = super().perturbation_dims()
        if cls._shift_layout is A1TaskEnv._shift_layout:
            dims = tuple(d for d in dims if d != "layout")
        return dims

    @classmethod
    def _refusal_reason(cls, dim: str) -> str:
        if dim == "layout" and cls._shift_layout is A1TaskEnv._shift_layout:
            return "its layout is part of the task's timing"
        return ""

    def _perturb_camera(self, p: EpisodePerturbation) -> None:
        """The front camera orbited (``ModelEdits``)."""
        p.record(self._edits.apply(p.params))

    _perturb_light = _perturb_background = _perturb_camera   # the lights, the table's and floor's colours

    def _perturb_robot(self, p: EpisodePerturbation) -> None:
        """The arm's start joints (and their command) offset, see :meth:`_perturbed_start`."""
        q0 = self.data.qpos[self._arm_qadr].copy()
        q, ctrl = self._perturbed_start(q0, p)
        self.data.qpos[self._arm_qadr] = q
        self.data.ctrl[:N_ARM] = ctrl

    def _perturb_layout(self, p: EpisodePerturbation) -> None:
        """Every task body moved by the drawn shift (the task's :meth:`_shift_layout`)."""
        self._shift_layout(np.asarray(p.params["shift"]))

    def task_instruction(self) -> str:
        """The instruction the task's :meth:`_init_episode` returned for this episode."""
        return self._task_text

    def _check_options(self, options: dict[str, Any]) -> None:
        """ValueError for a reset option value of the wrong type or out of range, before the
        reset does any work (values that depend on the episode's draws are checked in
        :meth:`_init_episode`)."""

    def _after_step(self) -> None:
        """Update privileged bookkeeping (events, stage) after physics."""

    def _task_info(self) -> dict[str, Any]:
        """Privileged info: must hold ``success``, ``stage``, ``events``, ``failure_tag``."""
        raise NotImplementedError

    def _numeric_task_info(self, info: dict[str, Any]) -> dict[str, Any]:
        """``info`` with the task's structured values (dicts, names) in a fixed-shape numeric
        form, for ``info="numeric"``; ``events`` and ``failure_tag`` are the base class's."""
        return info

    def _numeric_info(self, info: dict[str, Any]) -> dict[str, Any]:
        info = self._numeric_task_info(info)
        info["events"] = encode_events(info["events"], self.event_names)
        return info

    # ------------------------------------------------------------------- helpers
    def _jid(self, name: str) -> int:
        return mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, name)

    def _gid(self, name: str) -> int:
        return mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, name)

    def _bid(self, name: str) -> int:
        return mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, name)

    def set_free_body_pose(self, body: str, pos: np.ndarray, yaw: float = 0.0) -> None:
        """Place a free-jointed body at ``pos`` with a yaw rotation, zero velocity."""
        jnt = self.model.body_jntadr[self._bid(body)]
        qa, va = self.model.jnt_qposadr[jnt], self.model.jnt_dofadr[jnt]
        self.data.qpos[qa:qa + 3] = pos
        self.data.qpos[qa + 3:qa + 7] = (np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2))
        self.data.qvel[va:va + 6] = 0.0

    def shift_body(self, body: str, shift: np.ndarray) -> None:
        """Move a free or mocap body by ``shift`` (2,) metres in the table plane."""
        b = self._bid(body)
        mocap = int(self.model.body_mocapid[b])
        if mocap >= 0:
            self.data.mocap_pos[mocap, :2] += shift
            return
        j = int(self.model.body_jntadr[b])
        if j < 0 or int(self.model.jnt_type[j]) != mujoco.mjtJoint.mjJNT_FREE:
            raise ValueError(f"body {body!r} is neither free nor mocap")
        adr = int(self.model.jnt_qposadr[j])
        self.data.qpos[adr:adr + 2] += shift

    def body_pose(self, body: str) -> np.ndarray:
        """(7,) world position and (w, x, y, z) quaternion of a body."""
        b = self._bid(body)
        return np.concatenate([self.data.xpos[b], self.data.xquat[b]])

    @property
    def action_kind(self) -> str:
        """What an action means to learned agents (``registry.ACTION_KINDS``):
        ``joint_position`` in ``joint_pos`` mode, ``delta`` in ``ee_delta`` mode."""
        return "delta" if self.ee_controller is not None else "joint_position"

    @property
    def arm_qpos(self) -> np.ndarray:
        return self.data.qpos[self._arm_qadr].copy()

    @property
    def finger_opening(self) -> float:
        """Mean finger travel in metres (0 closed, 0.03 fully open)."""
        return float(self.data.qpos[self._finger_qadr].mean())

    def _update_pad_contacts(self) -> None:
        """Geoms touching each finger pad now (one vectorised pass per step)."""
        pairs = self.data.contact.geom[: self.data.ncon]
        touch = []
        for pad in self._pad_geoms:
            hit = (pairs == pad).any(axis=1)
            touch.append(set(pairs[hit].reshape(-1).tolist()) - {pad})
        self._pad_touch = tuple(touch)

    def touching_pads(self, geom: int) -> tuple[bool, bool]:
        """Whether the left and right finger pads touch ``geom`` now."""
        return geom in self._pad_touch[0], geom in self._pad_touch[1]

    def tcp_pose(self) -> np.ndarray:
        """(4,) float64: the measured TCP position (m, world frame) and yaw (rad)."""
        pos = self.data.site_xpos[self._tcp_site]
        return np.append(pos, tcp_yaw(self.data.site_xmat[self._tcp_site].reshape(3, 3)))

    @property
    def grip_command(self) -> float:
        """The gripper command in force, in [0, 1] (0 fully open)."""
        return float(1.0 - self.data.ctrl[N_ARM:].mean() / FINGER_TRAVEL)

    def arm_at_home(self) -> bool:
        """Arm within ``home_tolerance`` of home on every joint, gripper open, at rest."""
        err = np.abs(self.arm_qpos - self.home_qpos).max()
        speed = np.abs(self.data.qvel[self._arm_vadr]).max()
        return bool(err < self.config.home_tolerance and speed < 0.05
                    and self.finger_opening > 0.8 * FINGER_TRAVEL)

    # ---------------------------------------------------------------- gym API
    def _make_observation_space(self) -> spaces.Dict:
        d: dict[str, spaces.Space] = {
            "proprio": spaces.Box(-np.inf, np.inf, shape=(PROPRIO_DIM,), dtype=np.float32),
        }
        if self.observe_tcp:
            d["tcp_pose"] = spaces.Box(-np.inf, np.inf, shape=(TCP_POSE_DIM,), dtype=np.float32)
            if self.ee_controller is not None and self.observe_command:
                d["tcp_command"] = spaces.Box(-np.inf, np.inf, shape=(TCP_POSE_DIM,), dtype=np.float32)
        if self.obs_mode in ("state", "state+rgb"):
            d["objects"] = spaces.Box(-np.inf, np.inf, shape=(self.n_objects, 8), dtype=np.float32)
            d["fixtures"] = spaces.Box(-np.inf, np.inf, shape=(self.n_fixtures, 4), dtype=np.float32)
        if self.obs_mode in ("rgb", "state+rgb"):
            h, w = self.config.image_size
            for cam in CAMERAS:
                d[f"{cam}_rgb"] = spaces.Box(0, 255, shape=(h, w, 3), dtype=np.uint8)
        return spaces.Dict(self._add_instruction_space(d))

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        # Every argument is checked before any state changes (envs/inputs.py: one rule for
        # seeds and options across the envs; the task checks its option values).
        seed, options, perturbation = self._begin_reset(seed, options)
        self._check_options(options)
        self._seed_episode(seed)
        rng = self.np_random
        mujoco.mj_resetData(self.model, self.data)
        pert = self._draw_perturbation(perturbation, seed)
        if self._edits is None and perturbation is not None:
            self._edits = ModelEdits(self.model, "front", FRONT_CAMERA_TARGET, ("table", "floor"))
        if self._edits is not None:   # every reset starts from the model as built
            self._edits.restore()
        if self.ee_controller is None:
            noise = rng.uniform(-self.config.home_noise, self.config.home_noise, size=N_ARM)
            q0 = ctrl0 = HOME_QPOS + noise
        else:  # the same six draws, unscaled: the home TCP pose (ee_control.py) and its IK
            q0, ctrl0 = self.ee_controller.reset(rng.uniform(-1.0, 1.0, size=N_ARM), HOME_QPOS)
        grip0 = rng.uniform(0.0, self.start_grip_max) if self.start_grip_max > 0 else 0.0
        self.data.qpos[self._arm_qadr] = q0
        self.data.qpos[self._finger_qadr] = FINGER_TRAVEL * (1.0 - grip0)
        self.data.ctrl[:N_ARM] = ctrl0
        self.data.ctrl[N_ARM:] = FINGER_TRAVEL * (1.0 - grip0)
        self._task_text = self._init_episode(rng, options)
        self._apply_perturbation(pert)   # the hooks above, after the task placed its objects
        mujoco.mj_forward(self.model, self.data)
        for _ in range(self.config.settle_steps):
            mujoco.mj_step(self.model, self.data, nstep=self.config.n_substeps)
        self._good_qpos[:] = self.data.qpos
        self._good_qvel[:] = self.data.qvel
        self._elapsed = 0
        self._update_pad_contacts()
        self._after_step()
        return self._observation(), self._reset_info(self._info(physics_unstable=False))

    def _perturbed_start(self, q0: np.ndarray, pert: EpisodePerturbation) -> tuple[np.ndarray, np.ndarray]:
        """The robot perturbation: start joints ``q0`` (6,) offset by the drawn radius along
        the drawn direction (the other way, then half as far, until the joints are in range
        and the TCP is above the table); the joints and their command (6,) each."""
        lo, hi = ARM_JOINT_LIMITS[:, 0], ARM_JOINT_LIMITS[:, 1]

        def feasible(q: np.ndarray) -> bool:
            self.data.qpos[self._arm_qadr] = q
            mujoco.mj_kinematics(self.model, self.data)
            return bool((q > lo).all() and (q < hi).all() and self.data.site_xpos[self._tcp_site][2] > TABLE_CLEARANCE)

        q = pert.robot_start(q0, feasible)
        if self.ee_controller is None:
            return q, q.copy()
        return self.ee_controller.start_at(q)

    def validate_action(self, action: Any) -> np.ndarray:
        """The action as float64 of the action space's shape ((7,) ``joint_pos``, (5,)
        ``ee_delta``), clipped to the bounds, or ValueError."""
        return validate_box_action(action, self.action_space)

    def step(self, action):
        act = self.validate_action(action)
        if self.ee_controller is None:
            self.data.ctrl[:N_ARM] = act[:N_ARM]
            self.data.ctrl[N_ARM:] = FINGER_TRAVEL * (1.0 - act[N_ARM])
        else:
            q, grip = self.ee_controller.step(act)
            self.data.ctrl[:N_ARM] = q
            self.data.ctrl[N_ARM:] = FINGER_TRAVEL * (1.0 - grip)
        warn_before = self.data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number
        mujoco.mj_step(self.model, self.data, nstep=self.config.n_substeps)
        unstable = (self.data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number > warn_before
                    or not np.isfinite(self.data.qpos).all() or not np.isfinite(self.data.qvel).all()
                    or np.abs(self.data.qvel).max() > 1e3)
        if unstable:
            self.data.qpos[:] = self._good_qpos
            self.data.qvel[:] = self._good_qvel
            mujoco.mj_forward(self.model, self.data)
        else:
            self._good_qpos[:] = self.data.qpos
            self._good_qvel[:] = self.data.qvel
        self._elapsed += 1
        self._update_pad_contacts()
        self._after_step()
        info = self._info(physics_unstable=unstable)
        reward = float(info["success"])
        return self._observation(), reward, False, bool(unstable), info

    def _info(self, physics_unstable: bool) -> dict[str, Any]:
        info = self._task_info()
        info["physics_unstable"] = physics_unstable
        info["elapsed_steps"] = self._elapsed
        info["arm_at_home"] = self.arm_at_home()
        return self._info_form(info)

    def _observation(self) -> dict[str, Any]:
        return self._finish_observation(self._clean_observation())

    def _clean_observation(self) -> dict[str, Any]:
        obs: dict[str, Any] = {
            "proprio": np.concatenate([self.arm_qpos, [self.finger_opening]]).astype(np.float32),
        }
        if self.observe_tcp:
            obs["tcp_pose"] = self.tcp_pose().astype(np.float32)
            if self.ee_controller is not None and self.observe_command:
                pos, yaw = self.ee_controller.target
                obs["tcp_command"] = np.append(pos, yaw).astype(np.float32)
        if self.obs_mode in ("state", "state+rgb"):
            obs["objects"] = self._object_rows().astype(np.float32)
            obs["fixtures"] = self._fixture_rows().astype(np.float32)
        if self.obs_mode in ("rgb", "state+rgb"):
            for cam in CAMERAS:
                obs[f"{cam}_rgb"] = self.render_camera(cam)
        return obs

    def render_camera(self, camera: str) -> np.ndarray:
        """(H, W, 3) uint8 image from a named camera (``front`` or ``wrist``)."""
        if camera not in CAMERAS:
            raise ValueError(f"unknown camera {camera!r}; valid cameras: {', '.join(CAMERAS)}")
        if self._renderer is None:
            h, w = self.config.image_size
            claim_gl_context(f"{type(self).__name__}'s {camera} camera")
            try:
                self._renderer = mujoco.Renderer(self.model, height=h, width=w)
            except Exception as exc:  # no GL context: say why instead of MuJoCo's message
                raise RuntimeError(
                    f"could not create an offscreen OpenGL context for rendering (MUJOCO_GL="
                    f"{os.environ.get('MUJOCO_GL')!r}): import tfp_bench before mujoco so it can choose "
                    f"EGL/OSMesa, or set MUJOCO_GL=egl; `tfp-bench doctor` checks the backends") from exc
            _LIVE_ENVS.add(self)
            global _EXIT_HOOK
            if not _EXIT_HOOK:
                atexit.register(_close_renderers)
                _EXIT_HOOK = True
            self._scene_option = mujoco.MjvOption()
            self._scene_option.geomgroup[:] = (1, 1, 1, 0, 0, 0)  # hide sites' group and helpers
        self._renderer.update_scene(self.data, camera=camera, scene_option=self._scene_option)
        return self._renderer.render().copy()

    def render(self):
        if self.render_mode == "rgb_array":
            return self.render_camera("front")
        return None

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
