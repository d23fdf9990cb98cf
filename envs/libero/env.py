"""LIBERO's task suites as single-env Gymnasium envs with numpy observations.

Each env owns LIBERO's own ``OffScreenRenderEnv`` (robosuite 1.4, LIBERO's BDDL scenes and
assets, the Panda with its OSC_POSE controller at 20 Hz), built with
``hard_reset=False`` so a reset re-poses the scene instead of rebuilding it (0.3 s
instead of about 10 s). One LIBERO env per task, built on first use and kept (the most
recent ``max_task_envs``, about 1 GB each): an env with ``task_id=None`` serves the whole
suite, the task chosen by the seed. The task's facts are
in the ``LiberoEnv`` docstring (``tfp-bench describe TFP/LIBERO-Spatial-v0`` prints it).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from gymnasium import spaces

from tfp_bench.core.seeds import TEST_SEED_START, stream

from .. import rendering  # noqa: F401  (sets MUJOCO_GL before mujoco loads)
from ..rendering import claim_gl_context
from ..base import TaskEnv
from ..inputs import is_int
from ..perturbation import EpisodePerturbation
from ..perturbation.mujoco_edits import ModelEdits
from ..registry import SIMULATORS
from ..spaces import validate_box_action
from . import distractors
from .geometry import body_aabb, free_joint
from .premise import REST_SPEED
from .suites import (INIT_STATES_PER_TASK, MAX_SETTLE_STEPS, RESEAT, TASKS_PER_SUITE, WAIT_ACTION, WAIT_STEPS,
                     LiberoTask, libero_modules, max_movable, suite_spec, suite_tasks)

OBS_MODES: tuple[str, ...] = SIMULATORS["libero"].obs_modes
CAMERAS = {"front_rgb": "agentview", "wrist_rgb": "robot0_eye_in_hand"}
#: the layout kinds a LIBERO scene takes (it is rebuilt with distractor objects)
LAYOUT_KINDS = ("shift", "distractors")
#: the random stream LIBERO's global-RNG draws (fixture jitter, sampled layouts, robot
#: start noise) take from the episode seed
LIBERO_STREAM = 19


def episode_of(seed: int, task_id: int | None) -> tuple[int, int | None]:
    """(task, stored init state or None) of an episode seed.

    The protocol's test seeds (from ``TEST_SEED_START``) run LIBERO's stored init states.
    In a suite env (``task_id=None``) they go in blocks of ten: the i-th test seed is task
    ``(i // 10) % 10`` from init state ``i % 10 + 10 * (i // 100)``, so the first 100 are
    init states 0-9 of every task (the reduced protocol), the first 500 the published
    protocol (10 tasks x 50 init states), and consecutive seeds share a task (an
    evaluation switches scenes once per ten episodes). In a one-task env the i-th test
    seed is init state ``i % 50``. A training seed (below ``TEST_SEED_START``) never runs
    a stored init state: LIBERO's placement sampler draws a new layout of the same scene
    (``None``), task ``(seed // 10) % 10`` in a suite env, so demonstrations never see a
    test configuration.

    Example:
        >>> episode_of(TEST_SEED_START + 23, None), episode_of(TEST_SEED_START + 123, None)
        ((2, 3), (2, 13))
        >>> episode_of(TEST_SEED_START + 23, 4), episode_of(37, None)
        ((4, 23), (3, None))
    """
    per = TASKS_PER_SUITE
    if seed >= TEST_SEED_START:
        i = seed - TEST_SEED_START
        if task_id is None:
            return (i // per) % per, (i % per + per * (i // (per * per))) % INIT_STATES_PER_TASK
        return task_id, i % INIT_STATES_PER_TASK
    return ((seed // per) % per if task_id is None else task_id), None


@dataclass(frozen=True)
class LiberoConfig:
    """Settings of a LIBERO env.

    Attributes:
        suite: ``spatial``, ``object``, ``goal`` or ``long``.
        task_id: 0-9, LIBERO's task order; None serves every task of the suite (the seed
            picks it, see :func:`episode_of`).
        image_size: (height, width) of each camera in the rgb modes.
        max_task_envs: how many tasks' LIBERO envs a suite env keeps built (about 1 GB
            each); the least recently used one is closed when another is needed. Under
            ``layout``, one scene rebuilt with distractor objects is kept beside them.
        control_dt: seconds per env step (LIBERO runs at 20 Hz; fixed).
        fixes: apply the two start fixes for MuJoCo >= 3.4 (see ``LiberoEnv``); False
            runs LIBERO's plain procedure (10 wait steps), for the premise survey.
    """

    suite: str
    task_id: int | None = None
    image_size: tuple[int, int] = (128, 128)
    max_task_envs: int = 2
    control_dt: float = 0.05
    fixes: bool = True

    def __post_init__(self) -> None:
        suite_spec(self.suite)
        if self.task_id is not None and not (is_int(self.task_id) and 0 <= self.task_id < TASKS_PER_SUITE):
            raise ValueError(f"task_id must be None or an integer 0-{TASKS_PER_SUITE - 1}, got {self.task_id!r}")
        size = self.image_size
        if not (isinstance(size, (tuple, list)) and len(size) == 2
                and all(is_int(v) and 16 <= v <= 1024 for v in size)):
            raise ValueError(f"image_size must be (height, width) integers in [16, 1024], got {size!r}")
        object.__setattr__(self, "image_size", (int(size[0]), int(size[1])))
        if self.control_dt != 0.05:
            raise ValueError(f"LIBERO runs at 20 Hz (control_dt 0.05), got control_dt={self.control_dt!r}")
        if not (is_int(self.max_task_envs) and self.max_task_envs >= 1):
            raise ValueError(f"max_task_envs must be an integer >= 1, got {self.max_task_envs!r}")
        if not isinstance(self.fixes, (bool, np.bool_)):
            raise ValueError(f"fixes must be True or False, got {self.fixes!r}")


def _restore_grippers(env: Any) -> None:
    """Set each gripper's command back to its value in a new env. robosuite keeps the
    gripper's integrated command (``current_action``, moved by a step per action) on the
    model object, and a reset without rebuilding the model (``hard_reset=False``) leaves
    it where the last episode ended, so the next episode's fingers would depend on it."""
    for robot in env.robots:
        robot.gripper.current_action = np.zeros(robot.gripper.dof)


@dataclass(frozen=True)
class _Rebuilt:
    """A task's scene rebuilt with distractors: its LIBERO env, its model edits, and where
    the task's own joint values sit in its qpos and qvel (to set a stored init state)."""

    key: tuple[int, tuple[str, ...]]   # (task, distractor categories)
    env: Any
    edits: ModelEdits
    qpos: np.ndarray   # (nq_task,) int
    qvel: np.ndarray   # (nv_task,) int


def _task_joint_indices(e: Any) -> tuple[np.ndarray, np.ndarray]:
    """(qpos indices, qvel indices) of every joint of ``e``'s model but the distractors',
    in model order (the order of the task's own model, which its stored states follow)."""
    import mujoco

    m = e.sim.model._model
    sizes = {int(mujoco.mjtJoint.mjJNT_FREE): (7, 6), int(mujoco.mjtJoint.mjJNT_BALL): (4, 3)}
    qpos, qvel = [], []
    for j in range(m.njnt):
        if (mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) or "").startswith(distractors.PREFIX):
            continue
        nq, nv = sizes.get(int(m.jnt_type[j]), (1, 1))
        qpos.extend(range(m.jnt_qposadr[j], m.jnt_qposadr[j] + nq))
        qvel.extend(range(m.jnt_dofadr[j], m.jnt_dofadr[j] + nv))
    return np.asarray(qpos, np.intp), np.asarray(qvel, np.intp)


def _make_current(env: Any) -> None:
    """Make ``env``'s offscreen GL context the current one. robosuite makes a context
    current only when it is built, and renders into whichever is current, so with two
    scenes built in one process (a suite's tasks, a scene rebuilt with distractors) the
    older one would draw with the newer one's textures."""
    ctx = getattr(env.env.sim, "_render_context_offscreen", None)
    if ctx is not None:
        ctx.gl_ctx.make_current()


def _quat_xyzw_to_axis_angle(q: np.ndarray) -> np.ndarray:
    """(3,) axis-angle of a unit quaternion in robosuite's (x, y, z, w) order (the form
    openpi and LeRobot feed LIBERO policies)."""
    w = float(np.clip(q[3], -1.0, 1.0))
    den = np.sqrt(1.0 - w * w)
    if den < 1e-8:
        return np.zeros(3)
    return np.asarray(q[:3]) * 2.0 * np.arccos(w) / den


class LiberoEnv(TaskEnv):
    """A LIBERO suite (LIBERO's code, scenes and stored init states), one task per episode.

    **Task Description:** LIBERO's tabletop tasks with a Panda arm: each task is a BDDL
    problem (a scene, objects placed in regions, and goal relations such as
    ``On(bowl, plate)`` or ``Open(drawer)``) with a language instruction, LIBERO's
    ``task.language`` (the form every published number uses). Spatial: pick one of two
    identical black bowls, told apart only by where it stands, and place it on the plate.
    Object: pick a named grocery item and place it in the basket. Goal: one scene, ten
    different goals. Long (LIBERO-10): two-step tasks in varied scenes. 20 Hz control.

    **Randomizations:** a test seed picks a task and one of its 50 stored init states
    (:func:`episode_of`); LIBERO also jitters fixture positions on each reset from NumPy's
    global generator, which this env seeds from the episode seed (stream
    ``LIBERO_STREAM``) and restores afterwards, so a seed gives one episode and the
    caller's global generator is untouched. A training seed draws a new layout from
    LIBERO's placement sampler instead of a stored state. ``reset(options={"init_state":
    k})`` runs stored init state k (0-49) of the seed's task whatever the seed. After the
    state is set, 10 no-op steps with the gripper open let dropped objects settle, inside
    ``reset`` (not counted in the step budget), as in LIBERO's published protocol.

    **Deviations (MuJoCo 3.17, the project's pin):** LIBERO's stored states drop some
    objects from above their rest poses, and from MuJoCo 3.4 on (its box-box contact fix)
    two things come out differently from the published benchmark, so reset fixes them
    (``fixes=False`` turns both off): (1) Spatial task 5's bowl, dropped 11 cm onto the
    ramekin, bounces off it (the task's premise, "the bowl on the ramekin", fails in 50 of
    50 init states): it is held still through the wait steps, then set down centred on the
    settled ramekin 2 mm above it, and 10 more wait steps run (``suites.RESEAT``); (2)
    where an object still moves faster than 2 cm/s after the wait (Long tasks 0, 1 and 7
    throw theirs up to a metre), up to 50 more wait steps run until everything is at rest
    (``info["settle_steps"]``). The premise survey over all 40 tasks x 50 init states
    (``scripts/libero_premise.py``, output in docs/libero_premise.txt) checks both.

    **Success Conditions:** LIBERO's ``_check_success``: every goal relation of the BDDL
    problem holds. Success ends the episode (``terminated``); otherwise it is truncated at
    the suite's step budget (the registration's time limit: Spatial 220, Object 280, Goal
    300, Long 520 steps after the wait, as openpi's and OpenVLA's evaluators).

    **Memory Requirement:** none by design: LIBERO is the clean reference the memory
    tasks are compared against (the TFP paper's main table). Long-horizon tasks need the
    policy to know which of two steps it is in, which the scene mostly shows.

    Observation (``spaces.Dict``; ``instruction`` in every mode, as on every tfp-bench env):
      - ``proprio`` (8,): end-effector position (3, m, world frame), its orientation as
        axis-angle (3, rad) and the two finger joint positions (2, m), the 8-D robot state
        openpi and LeRobot give LIBERO policies.
      - ``state`` modes: ``objects`` (N, 8) per object then fixture of the task (BDDL
        order, the table left out): position (3), quaternion (w, x, y, z) (4) and a
        presence flag (1); N is the suite's largest count, rows past a task's own are zero.
      - ``rgb`` modes: ``front_rgb`` (LIBERO's ``agentview``) and ``wrist_rgb``
        (``robot0_eye_in_hand``), (H, W, 3) uint8 turned upright (LIBERO renders them
        upside down; openpi and OpenVLA turn them the same way), 128 x 128 by default.
    No step counter or stage is observed.

    Action (7,) in [-1, 1]: LIBERO's OSC_POSE delta end-effector pose (position up to
    0.05 m and axis-angle rotation up to 0.5 rad per step) and the gripper (-1 open,
    +1 close). Out-of-bounds actions are clipped; wrong shapes or non-finite values raise.

    Reward: 1.0 on the step that succeeds, else 0.0.

    ``info`` (privileged): ``success``, ``stage`` (how many goal relations hold now),
    ``failure_tag`` (None on success, else ``Exec``), ``suite``, ``task_id``,
    ``init_state`` (the stored state's index, -1 for a sampled layout), ``settle_steps`` (the
    extra wait steps reset ran), ``elapsed_steps``; after a perturbed reset,
    ``perturbation``.

    Perturbations: ``perturbation="dim:level"`` (``reset(options={"perturbation": ...})``
    for one episode) applies one of LIBERO-plus's seven dimensions at run time, drawn from
    the episode seed in physical units, before the wait steps (docs/perturbations.md).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}
    SUITE: str = "spatial"
    valid_options = ("init_state",)
    n_joints = 7
    layout_kinds = LAYOUT_KINDS
    episode_seed_end = TEST_SEED_START

    def __init__(self, obs_mode: str = "state", render_mode: str | None = None, instruction: str = "text",
                 info: str = "readable", task_id: int | None = None, image_size: tuple[int, int] = (128, 128),
                 fixes: bool = True, max_task_envs: int = 2, suite: str | None = None,
                 perturbation: Any = None) -> None:
        self._init_contract(instruction, info)
        if obs_mode not in OBS_MODES:
            raise ValueError(f"unknown obs_mode {obs_mode!r}; valid obs modes: {', '.join(OBS_MODES)}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"unknown render_mode {render_mode!r}; valid: None, 'rgb_array'")
        self.config = LiberoConfig(suite=suite or self.SUITE, task_id=task_id, image_size=image_size, fixes=fixes,
                                   max_task_envs=max_task_envs)
        self.obs_mode, self.render_mode = obs_mode, render_mode
        self.tasks: tuple[LiberoTask, ...] = suite_tasks(self.config.suite)
        self.cameras = CAMERAS if "rgb" in obs_mode else {}
        self.n_objects = max_movable(self.config.suite)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(7,), dtype=np.float32)
        obs: dict[str, spaces.Space] = {"proprio": spaces.Box(-np.inf, np.inf, (8,), np.float32)}
        if "state" in obs_mode:
            obs["objects"] = spaces.Box(-np.inf, np.inf, (self.n_objects, 8), np.float32)
        h, w = self.config.image_size
        for key in self.cameras:
            obs[key] = spaces.Box(0, 255, (h, w, 3), np.uint8)
        self.observation_space = spaces.Dict(self._add_instruction_space(obs))
        self._envs: dict[int, Any] = {}
        #: the scene rebuilt with distractor objects (the last one only)
        self._distracted: _Rebuilt | None = None
        self._current: Any = None          # the LIBERO env of the episode
        self._problems: Any = None         # a temporary folder for the rebuilt BDDL problems
        self._distractors: list[str] = []  # the episode's distractor object names
        self._init_perturbation(perturbation)
        self._edits: dict[int, ModelEdits] = {}
        self._episode_edits: ModelEdits | None = None   # the edits of the episode's scene
        self.task: LiberoTask = self.tasks[task_id or 0]
        self.init_state: int = -1
        self.settle_steps = 0
        self._steps = 0

    # ------------------------------------------------------------------ API
    def task_instruction(self) -> str:
        """The task's language (``instruction`` is it, paraphrased under the language perturbation)."""
        return self.task.language

    @property
    def sim_env(self):
        """LIBERO's own env of the current episode (privileged: experts and checks read it)."""
        return self._episode_env().env

    def _episode_env(self):
        """The LIBERO env the episode runs in: the task's, or its scene rebuilt with the
        episode's distractors."""
        if self._current is None:
            self._current = self._libero_env(self.task.task_id)
        return self._current

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Options: ``init_state`` (0-49) runs that stored init state of the seed's task.
        ``seed`` is None or an integer in [0, 2**32), as on every tfp-bench env."""
        seed, options, perturbation = self._begin_reset(seed, options)
        k_opt = options.get("init_state")
        if k_opt is not None and not (is_int(k_opt) and 0 <= k_opt < INIT_STATES_PER_TASK):
            raise ValueError(f"reset option init_state must be an integer 0-{INIT_STATES_PER_TASK - 1}, got {k_opt!r}")
        seed = self._seed_episode(seed)
        task_id, k = episode_of(seed, self.config.task_id)
        if k_opt is not None:
            k = int(k_opt)
        self.task, self.init_state, self._steps = self.tasks[task_id], (-1 if k is None else k), 0
        pert = self._draw_perturbation(perturbation, seed)
        placer = None
        if pert.params.get("kind") == "distractors":
            placer = np.random.default_rng(pert.params["distractor_seed"])
            count = int(pert.params["magnitude"])
            classes = distractors.choose_classes(self.task.problem(), count,
                                                 distractors.category_rng(self.config.suite, task_id, count))
            env = self._distractor_env(task_id, classes)
            self._distractors = distractors.distractor_names(classes)
            pert.record({"objects": list(classes)})
        else:
            env, self._distractors = self._libero_env(task_id), []
        self._current = env
        _make_current(env)
        saved = np.random.get_state()
        try:
            np.random.seed(int(stream(seed, LIBERO_STREAM).generate_state(1)[0]))
            _restore_grippers(env.env)
            raw = env.reset()
            if k is not None:
                raw = env.set_init_state(self._full_state(env.env, self.task.init_states[k]))
            self._perturb(task_id, env.env, pert)
            if placer is not None:
                objects = self.task.objects()
                fixtures = self.task.movable()[len(objects):]
                pert.record({"positions": distractors.place(env.env, objects, fixtures, self._distractors, placer)})
            raw = self._settle(env)
        finally:
            np.random.set_state(saved)
        return self._observation(raw), self._reset_info(self._info())

    def _full_state(self, e: Any, state: np.ndarray) -> np.ndarray:
        """A stored init state ``[time, qpos, qvel]`` of the task, as a state of ``e``'s
        model: the same, or, in a scene rebuilt with distractors, the task's joints set
        from it (they keep their order) and the distractors' left where the sampler put them."""
        if not self._distractors:
            return state
        qpos, qvel = self._distracted.qpos, self._distracted.qvel
        if 1 + len(qpos) + len(qvel) != state.shape[0]:
            raise RuntimeError(f"the scene with distractors has {len(qpos)} + {len(qvel)} task joint values, the "
                               f"stored state {state.shape[0] - 1}")
        full = np.concatenate([[e.sim.data.time], e.sim.data.qpos, e.sim.data.qvel])
        full[0] = state[0]
        full[1 + qpos] = state[1:1 + len(qpos)]
        full[1 + e.sim.model.nq + qvel] = state[1 + len(qpos):]
        return full

    def _perturb(self, task_id: int, e: Any, pert: EpisodePerturbation) -> None:
        """Restore the episode's model to its nominal values, then apply the episode's
        perturbation ``pert`` (before the wait steps, so the scene settles under it)."""
        if self._distractors:
            edits = self._distracted.edits
        else:
            edits = self._edits.get(task_id)
            if edits is None and pert.dim is not None:
                edits = self._edits[task_id] = _model_edits(e)
        if edits is not None:
            edits.rebase_bodies()   # this reset's sampler placed the fixtures: that is their nominal pose
            edits.restore()
        self._episode_edits = edits
        self._apply_perturbation(pert)   # the hooks below
        e.sim.forward()

    # -------------------------------------------------------- perturbation hooks
    def _perturb_camera(self, p: EpisodePerturbation) -> None:
        """``agentview`` orbited (``ModelEdits``)."""
        p.record(self._episode_edits.apply(p.params))

    _perturb_light = _perturb_background = _perturb_camera   # the lights; the table's, floor's and walls' colours

    def _perturb_layout(self, p: EpisodePerturbation) -> None:
        """A shift: the fixtures moved by the model edits, the objects here. Distractors:
        the scene was rebuilt with them before the reset (:meth:`reset`)."""
        p.record(self._episode_edits.apply(p.params))
        if "shift" in p.params:
            e = self.sim_env
            for name in self.task.movable():
                try:
                    qa, _ = free_joint(e, name)
                except ValueError:
                    continue
                e.sim.data.qpos[qa:qa + 2] += np.asarray(p.params["shift"])

    def _perturb_robot(self, pert: EpisodePerturbation) -> None:
        """The arm's joints offset by the drawn radius along the drawn direction (the other
        way, then half as far, until they are in range and the robot touches nothing), and
        OSC's nullspace posture set to them (else it pulls the arm back)."""
        e = self.sim_env
        robot = e.robots[0]
        idx = np.asarray(robot._ref_joint_pos_indexes)
        m, d = e.sim.model._model, e.sim.data._data
        q0 = d.qpos[idx].copy()
        lo, hi = m.jnt_range[robot._ref_joint_indexes].T

        def feasible(q: np.ndarray) -> bool:
            d.qpos[idx] = q
            e.sim.forward()
            return bool((q > lo).all() and (q < hi).all() and not _robot_in_contact(e))

        q = pert.robot_start(q0, feasible)
        d.qpos[idx] = q
        d.qvel[robot._ref_joint_vel_indexes] = 0.0
        e.sim.forward()
        robot.controller.update_initial_joints(q)

    def reset_to_state(self, task_id: int, state: np.ndarray) -> tuple[dict[str, Any], dict[str, Any]]:
        """Start task ``task_id`` from a flattened MuJoCo state ``[time, qpos, qvel]`` (a
        recorded demonstration's first state), with no wait steps, as LIBERO replays its
        demonstrations. Privileged: for converting and replaying recorded demonstrations."""
        if not (is_int(task_id) and 0 <= task_id < TASKS_PER_SUITE):
            raise ValueError(f"task_id must be an integer 0-{TASKS_PER_SUITE - 1}, got {task_id!r}")
        if self.config.task_id is not None and task_id != self.config.task_id:
            raise ValueError(f"this env serves task {self.config.task_id} only, got task_id={task_id}")
        state = np.asarray(state, dtype=np.float64).reshape(-1)
        expected = self.tasks[task_id].init_states.shape[1]
        if state.shape != (expected,):
            raise ValueError(f"a {self.config.suite} task {task_id} state has {expected} values "
                             f"([time, qpos, qvel]), got {state.shape[0]}")
        self.task, self.init_state, self._steps, self.settle_steps = self.tasks[task_id], -1, 0, 0
        env = self._current = self._libero_env(task_id)
        self._distractors = []
        _make_current(env)
        saved = np.random.get_state()
        try:
            np.random.seed(0)
            _restore_grippers(env.env)
            env.reset()
            self._perturb(task_id, env.env, EpisodePerturbation.none())   # a replay runs the clean scene
            raw = env.set_init_state(state)
        finally:
            np.random.set_state(saved)
        return self._observation(raw), self._info()

    def step(self, action: Any):
        act = validate_box_action(action, self.action_space)
        env = self._episode_env()
        _make_current(env)
        raw, _, _, _ = env.step(act)
        self._steps += 1
        info = self._info()
        return self._observation(raw), float(info["success"]), bool(info["success"]), False, info

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            return None
        h, w = self.config.image_size
        _make_current(self._episode_env())
        return self.sim_env.sim.render(camera_name=CAMERAS["front_rgb"], height=h, width=w)[::-1, ::-1].copy()

    def close(self) -> None:
        for env in self._envs.values():
            env.close()
        if self._distracted is not None:
            self._distracted.env.close()
        if self._problems is not None:
            self._problems.cleanup()
        self._envs, self._distracted, self._current, self._problems = {}, None, None, None

    # ------------------------------------------------------ privileged state
    def object_pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(position (3,), quaternion wxyz (4,)) of one of the task's objects or fixtures."""
        e = self.sim_env
        body = e.obj_body_id[name]
        return np.array(e.sim.data.body_xpos[body]), np.array(e.sim.data.body_xquat[body])

    def eef_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """(position (3,), quaternion xyzw (4,)) of the end effector, robosuite's form."""
        e = self.sim_env
        site = e.robots[0].eef_site_id
        pos = np.array(e.sim.data.site_xpos[site])
        from robosuite.utils.transform_utils import mat2quat

        return pos, np.asarray(mat2quat(np.array(e.sim.data.site_xmat[site]).reshape(3, 3)))

    def goal_relations(self) -> list[tuple[list[str], bool]]:
        """Each BDDL goal relation of the current task and whether it holds now."""
        e = self.sim_env
        return [(list(g), bool(e._eval_predicate(g))) for g in e.parsed_problem["goal_state"]]

    @property
    def elapsed_steps(self) -> int:
        return self._steps

    # -------------------------------------------------------------- helpers
    def _libero_env(self, task_id: int):
        env = self._envs.pop(task_id, None)
        if env is None:
            while len(self._envs) >= self.config.max_task_envs:   # close the least recently used
                old = self._envs.pop(next(iter(self._envs)))
                if old is self._current:
                    self._current = None
                old.close()
            env = self._build(self.tasks[task_id].bddl_file)
        self._envs[task_id] = env   # last = most recently used
        return env

    def _distractor_env(self, task_id: int, classes: tuple[str, ...]):
        """The task's scene rebuilt with one object of each of ``classes`` (kept until the
        next episode asks for another set; about 4 s to build)."""
        key = (task_id, classes)
        if self._distracted is not None and self._distracted.key == key:
            return self._distracted.env
        if self._distracted is not None:
            if self._distracted.env is self._current:
                self._current = None
            self._distracted.env.close()
            self._distracted = None
        if self._problems is None:   # the rebuilt problems' BDDL files, removed with the env
            import tempfile

            self._problems = tempfile.TemporaryDirectory(prefix="tfp-distractors-")
        task = self.tasks[task_id]
        env = self._build(distractors.write_problem(task.bddl_file, task.problem(), classes, self._problems.name))
        self._distracted = _Rebuilt(key, env, _model_edits(env.env), *_task_joint_indices(env.env))
        return env

    def _build(self, bddl_file: str):
        claim_gl_context("a LIBERO scene (robosuite makes an offscreen context even in state mode)")
        lib = libero_modules()
        h, w = self.config.image_size
        rgb = bool(self.cameras)
        spec = suite_spec(self.config.suite)
        return lib.OffScreenRenderEnv(
            bddl_file_name=bddl_file, hard_reset=False, ignore_done=True,
            horizon=spec.max_steps + WAIT_STEPS + 1000, use_camera_obs=rgb,
            has_offscreen_renderer=rgb or self.render_mode is not None,
            camera_names=list(CAMERAS.values()), camera_heights=h, camera_widths=w)

    def _settle(self, env) -> dict[str, Any]:
        """The wait steps after an init state is set, and the two fixes for MuJoCo >= 3.4
        (see the class docstring); the observation after them."""
        e = env.env
        reseat = RESEAT.get((self.config.suite, self.task.task_id), ()) if self.config.fixes else ()
        held = {upper: e.sim.data.qpos[free_joint(e, upper)[0]:][:7].copy() for upper, _ in reseat}
        raw = None
        for _ in range(WAIT_STEPS):
            for upper, q in held.items():  # the upper object waits, still, while the rest settles
                qa, va = free_joint(e, upper)
                e.sim.data.qpos[qa:qa + 7], e.sim.data.qvel[va:va + 6] = q, 0.0
            if held:
                e.sim.forward()
            raw, _, _, _ = env.step(WAIT_ACTION)
        if reseat:
            for upper, lower in reseat:  # then it is set down on the lower one, 2 mm above it
                qa, va = free_joint(e, upper)
                gap = body_aabb(e, upper)[0][2] - body_aabb(e, lower)[1][2]
                e.sim.data.qpos[qa:qa + 2] = e.sim.data.body_xpos[e.obj_body_id[lower]][:2]
                e.sim.data.qpos[qa + 2] -= gap - 0.002
                e.sim.data.qvel[va:va + 6] = 0.0
            e.sim.forward()
            for _ in range(WAIT_STEPS):
                raw, _, _, _ = env.step(WAIT_ACTION)
        self.settle_steps = 0
        while self.config.fixes and self.settle_steps < MAX_SETTLE_STEPS:
            if max(self._speeds().values(), default=0.0) <= REST_SPEED:
                break
            raw, _, _, _ = env.step(WAIT_ACTION)
            self.settle_steps += 1
        return raw

    def _speeds(self) -> dict[str, float]:
        """Each object's and fixture's linear speed (m/s)."""
        e = self.sim_env
        return {n: float(np.linalg.norm(e.sim.data.get_body_xvelp(e.sim.model.body_id2name(e.obj_body_id[n]))))
                for n in self.task.movable() + self._distractors}

    def _observation(self, raw: dict[str, Any]) -> dict[str, Any]:
        proprio = np.concatenate([raw["robot0_eef_pos"], _quat_xyzw_to_axis_angle(raw["robot0_eef_quat"]),
                                  raw["robot0_gripper_qpos"]]).astype(np.float32)
        out: dict[str, Any] = {"proprio": proprio}
        if "state" in self.obs_mode:
            rows = np.zeros((self.n_objects, 8), np.float32)
            for i, name in enumerate(self.task.movable()):
                pos, quat = self.object_pose(name)
                rows[i] = np.concatenate([pos, quat, [1.0]])
            out["objects"] = rows
        for key, cam in self.cameras.items():
            out[key] = np.ascontiguousarray(raw[f"{cam}_image"][::-1, ::-1])
        return self._finish_observation(out)   # the noise dimension corrupts the static camera only

    def _info(self) -> dict[str, Any]:
        relations = self.goal_relations()
        success = bool(self.sim_env._check_success())
        tag = None if success else "Exec"
        info: dict[str, Any] = {"success": success, "stage": sum(ok for _, ok in relations), "failure_tag": tag,
                                "suite": self.config.suite, "task_id": self.task.task_id,
                                "init_state": self.init_state, "settle_steps": self.settle_steps,
                                "elapsed_steps": self._steps}
        return self._info_form(info)

    def _numeric_info(self, info: dict[str, Any]) -> dict[str, Any]:
        del info["suite"]   # the env's config says it
        return info


#: the surfaces the background dimension recolours, the first of each group the scene has
#: (tabletop scenes: the table and the walls; floor scenes: the floor and the walls)
SURFACES = (("table_texture", "table_mat", "floorplane"), ("walls_mat", "wall_mat", "floorplane"))


def _model_edits(e: Any) -> ModelEdits:
    """The model edits of a LIBERO scene: ``agentview`` orbits the point of its optical
    axis nearest the task's objects."""
    import mujoco

    m = e.sim.model._model
    names = {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_MATERIAL, i) for i in range(m.nmat)}
    mats = []
    for group in SURFACES:
        found = next((n for n in group if n in names and n not in mats), None)
        if found is not None:
            mats.append(found)
    cam = m.camera("agentview").id
    pos = m.cam_pos[cam].copy()
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, m.cam_quat[cam])
    axis = -rot.reshape(3, 3)[:, 2]          # a camera looks down its -z axis
    centre = np.mean([e.sim.data.body_xpos[b] for b in e.obj_body_id.values()], axis=0)
    pivot = pos + axis * max(float((centre - pos) @ axis), 0.1)
    fixed = tuple(int(b) for b in e.obj_body_id.values() if int(m.body_parentid[b]) == 0 and int(m.body_jntnum[b]) == 0)
    return ModelEdits(m, "agentview", pivot, tuple(mats), fixed)


def _robot_in_contact(e: Any) -> bool:
    """Whether a robot geom touches anything but the robot (after ``sim.forward``)."""
    import mujoco

    m, d = e.sim.model._model, e.sim.data._data
    def body(g: int) -> str:
        return mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, int(m.geom_bodyid[g])) or ""

    def arm(name: str) -> bool:   # the moving links and the hand (the pedestal stands on the floor)
        return name.startswith(("robot0_link", "robot0_right_hand", "gripper"))

    robotish = ("robot", "gripper", "mount")
    for c in d.contact[:d.ncon]:
        a, b = body(c.geom1), body(c.geom2)
        if c.dist < 0 and ((arm(a) and not b.startswith(robotish)) or (arm(b) and not a.startswith(robotish))):
            return True
    return False


class LiberoSpatialEnv(LiberoEnv):
    __doc__ = LiberoEnv.__doc__
    SUITE = "spatial"


class LiberoObjectEnv(LiberoEnv):
    __doc__ = LiberoEnv.__doc__
    SUITE = "object"


class LiberoGoalEnv(LiberoEnv):
    __doc__ = LiberoEnv.__doc__
    SUITE = "goal"


class LiberoLongEnv(LiberoEnv):
    __doc__ = LiberoEnv.__doc__
    SUITE = "long"


__all__ = ["CAMERAS", "LIBERO_STREAM", "LiberoConfig", "LiberoEnv", "LiberoGoalEnv",
           "LiberoLongEnv", "LiberoObjectEnv", "LiberoSpatialEnv", "episode_of"]
