"""Scripted expert of the LIBERO suites: pick-and-place from privileged poses with LIBERO's
OSC delta-pose controller.

It reads the task's first goal relation that does not hold yet, ``On(A, B)`` or
``In(A, region)``, and moves A there in phases: above the grasp point, down, close, lift,
over the target, down, open, up; then it goes on to the next unmet relation (Long's
two-step tasks), or tries the same one again (up to three times) if it still fails. The
grasp follows from A's bounding box: an object that fits between the fingers (<= 7 cm
across the closing axis, turned 90 degrees about z when that makes it fit) is held at its
centre, a wider one (a bowl or a plate) by its rim. Where the hand goes is checked
against the scene by casting rays down through MuJoCo's model: a centre grasp turns the
hand (in 15-degree steps) until the palm clears the neighbours, a rim grasp takes the
first side and axis (22.5-degree steps) where the outer finger's footprint is free down
to the closing height (a drawer's walls, a cabinet's top); a retry takes the next free
choice. Relations it cannot act on (``Open``, ``Close``, ``TurnOn``: articulated fixtures)
make it hold still: Goal and Long tasks that need them are not solved by it.

Closed loop: each action is a proportional step toward the phase's target from the
measured end-effector pose; phases end when the target is reached (or after a step
limit). ``predict_chunk`` rolls the same rule forward on a kinematic model of the arm (it
moves toward the target at the controller's measured speed), so the executor's chunks
are what the expert would do; each new query re-plans from the measured pose. A rim grasp
(a bowl's thin wall, millimetres to spare) is stricter: its chunks close or open the
gripper only at their first step, on a measured arrival, the actions ``act`` consumes
are the chunk's own, the descents end after 25 steps, and the set-down ends on contact. Seeded variation: the proportional gain
(the arm's speed) drawn per episode from ``rng``.

Signature as every expert: ``LiberoExpert(rng)``, ``reset(env)``, ``act(env)``,
``predict_chunk(env, H)``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .geometry import body_aabb, surface_height

POS_SCALE = 0.05      # OSC_POSE: metres per unit action (controller output_max)
ROT_SCALE = 0.5       # radians per unit action
TRACK_SPEED = 0.012   # metres per step the arm measurably moves at a saturated action
FINGER_SPAN = 0.07    # widest object the fingers close around at its centre (m)
FINGERTIP = 0.011     # how far the fingertips reach below the eef site (m)
OUTER_FINGER = (0.025, 0.04, 0.055)  # the outer finger's extent from the eef on the closing axis, half open (m)
PALM_HALF = (0.10, 0.035)  # the hand's half extent on the closing axis and across it (m)
PALM_BOTTOM = 0.03    # the hand's underside above the eef site (m)
BLOCK_TOL = 0.01      # a surface this far above the fingertips' closing height still lets them in (m)


@dataclass(frozen=True)
class LiberoExpertConfig:
    """Geometry and timing of the scripted pick-and-place.

    Attributes:
        approach: height above the grasp point to descend from (m).
        lift: height of the carry above the highest of start and target (m).
        grasp_depth: how far below an object's top the fingertips close (m, at most
            half its height).
        rim_inset: distance of a rim grasp from the object's edge (m).
        rim_depth: how far below the rim the fingertips close in a rim grasp (m).
        place_clearance: gap between the held object's bottom and the target's top
            when it is let go (m).
        set_down_gap: the lowering also ends once the held object's bottom is this close
            to the target's top (it has touched down short of the planned height).
        reach_tol: distance at which a position target counts as reached (m).
        yaw_tol: orientation error (rad) below which the hand counts as turned to the
            grasp (the descent waits for it).
        close_steps, open_steps: gripper steps.
        narrow_steps: closing steps at the start of a rim grasp's descent (each moves the
            gripper command a quarter of its range), so the fingers straddle the rim
            half open and clear what stands around the object.
        gain: proportional gain, action units per metre (saturates at 1).
        speed_jitter: the gain scaled by U[1 - j, 1 + j] per episode.
        max_phase_steps: a phase ends after this many steps whatever the error;
            ``max_descend_steps`` for the descents to the grasp and the set-down, where
            contact can hold the hand a few millimetres off its target.
        max_tries: attempts per goal relation; a move that ends with the relation still
            unmet is tried again (a rim grasp from the other side).
    """

    approach: float = 0.10
    lift: float = 0.10
    grasp_depth: float = 0.025
    rim_inset: float = 0.009
    rim_depth: float = 0.02
    place_clearance: float = 0.02
    set_down_gap: float = 0.01
    reach_tol: float = 0.008
    yaw_tol: float = 0.05
    close_steps: int = 12
    narrow_steps: int = 2
    open_steps: int = 10
    gain: float = 40.0
    speed_jitter: float = 0.15
    max_phase_steps: int = 80
    max_descend_steps: int = 25
    max_tries: int = 3


PHASES = ("above", "descend", "close", "lift", "carry", "lower", "open", "retreat", "done")
CLOSED = frozenset({"close", "lift", "carry", "lower"})  # phases with the gripper closed


@dataclass(frozen=True)
class _State:
    """The expert's progress: phase, steps spent in it, and the plan of the move."""

    phase: str = "above"
    steps: int = 0
    obj: str | None = None
    grasp: tuple[float, float, float] = (0.0, 0.0, 0.0)   # eef position to close at
    place: tuple[float, float, float] = (0.0, 0.0, 0.0)   # eef position to open at
    carry_z: float = 0.0
    yaw: float = 0.0                                       # eef yaw target (rad, world z)
    target: str | None = None                              # where the object goes (object or region)
    rim: bool = False                                      # a rim grasp (a wide object)


class LiberoExpert:
    """Pick-and-place for ``On``/``In`` goal relations (see the module docstring)."""

    def __init__(self, rng: np.random.Generator, config: LiberoExpertConfig = LiberoExpertConfig()) -> None:
        if not isinstance(rng, np.random.Generator):
            raise ValueError(f"LiberoExpert needs a numpy Generator, got {type(rng).__name__}")
        self.rng, self.config = rng, config
        self.gain = config.gain
        self.state = _State()
        self._pending: list[tuple[np.ndarray, _State]] = []
        self._start_rot = np.eye(3)
        self._tries: dict[tuple[str, ...], int] = {}

    # ------------------------------------------------------------------ API
    def reset(self, env) -> None:
        env = env.unwrapped
        c = self.config
        self.gain = c.gain * float(self.rng.uniform(1 - c.speed_jitter, 1 + c.speed_jitter))
        self._start_rot = _eef_rot(env)
        self._tries = {}
        self._pending = []
        self.state = self._plan(env)

    def act(self, env) -> np.ndarray:
        """The next action, consumed. In a rim grasp after ``predict_chunk`` it is that
        chunk's next action and state (what the executor ran); otherwise it is computed
        from the measured pose."""
        env = env.unwrapped
        if self._pending and self.state.rim:
            action, self.state = self._pending.pop(0)
        else:
            pos, rot = _eef_pos(env), _eef_rot(env)
            action, self.state = self._step(env, self.state, pos, rot)
        if self.state.phase == "done" and self._next_relation(env) is not None:
            self.state = self._plan(env)
            self._pending = []
        return action

    def predict_chunk(self, env, horizon: int) -> np.ndarray:
        """The next ``horizon`` actions from the measured pose, on the kinematic model. In a
        rim grasp only the first step may open or close the gripper (its phase change is
        judged on the measured pose); later steps hold the phase rather than switch the
        gripper on a predicted arrival, so a chunk never grasps where the arm has not been
        seen to be."""
        env = env.unwrapped
        pos, rot = _eef_pos(env), _eef_rot(env)
        state, out = self.state, []
        for i in range(horizon):
            action, nxt = self._step(env, state, pos, rot)
            if state.rim and i > 0 and (nxt.phase in CLOSED) != (state.phase in CLOSED):
                nxt = replace(state, steps=state.steps + 1)   # the switch waits for the next query
            out.append((action, nxt))
            state = nxt
            pos = pos + np.clip(action[:3], -1, 1) * TRACK_SPEED
        self._pending = list(out)
        return np.stack([a for a, _ in out])

    # -------------------------------------------------------------- planning
    def _next_relation(self, env) -> list[str] | None:
        for rel, ok in env.goal_relations():
            if not ok and rel[0] in ("on", "in") and self._tries.get(tuple(rel), 0) < self.config.max_tries:
                return rel
        return None

    def _plan(self, env) -> _State:
        """A new move for the first unmet ``On``/``In`` relation, or ``done``."""
        rel = self._next_relation(env)
        if rel is None:
            return _State(phase="done")
        attempt = self._tries.get(tuple(rel), 0)
        self._tries[tuple(rel)] = attempt + 1
        c = self.config
        e = env.sim_env
        obj, target = rel[1], rel[2]
        lo, hi = body_aabb(e, obj)
        centre = (lo + hi) / 2
        size = hi - lo
        base_yaw = _yaw(self._start_rot)
        # the fingers close along the eef's x axis (world y at LIBERO's start pose)
        closing = self._start_rot[:, 0]
        across = abs(closing[0]) * size[0] + abs(closing[1]) * size[1]
        other = abs(closing[1]) * size[0] + abs(closing[0]) * size[1]
        grasp = centre.copy()
        grasp[2] = max(hi[2] - min(c.grasp_depth, size[2] / 2), lo[2] + FINGERTIP + 0.003)
        yaw, rim = base_yaw, False
        if across <= FINGER_SPAN or other <= FINGER_SPAN:   # a centre grasp, turned where the hand has room
            yaw = _centre_yaw(env, obj, size, grasp, base_yaw, 0.0 if across <= FINGER_SPAN else np.pi / 2,
                              closing, attempt)
        elif across > FINGER_SPAN:    # a rim grasp, on the first free side (see _rim_grasp)
            xy, yaw = _rim_grasp(env, obj, centre, size, hi[2], base_yaw, closing, attempt, c)
            grasp[:2] = xy
            rim = True
            grasp[2] = max(hi[2] - min(c.rim_depth, size[2] / 2), lo[2] + FINGERTIP + 0.003)
        tlo, thi, tcentre = _target_box(env, target)
        hold = grasp - np.array([centre[0], centre[1], lo[2]])    # eef relative to the object's bottom centre
        place = np.array([tcentre[0] + hold[0], tcentre[1] + hold[1], thi[2] + c.place_clearance + hold[2]])
        carry_z = max(hi[2], place[2], grasp[2]) + c.lift
        return _State(phase="above", obj=obj, grasp=tuple(grasp), place=tuple(place), carry_z=float(carry_z),
                      yaw=float(yaw), target=target, rim=bool(rim))

    # ------------------------------------------------------------- stepping
    def _limit(self, s: _State) -> int:
        c = self.config
        return c.max_descend_steps if s.rim and s.phase in ("descend", "lower") else c.max_phase_steps

    def _step(self, env, s: _State, pos: np.ndarray, rot: np.ndarray) -> tuple[np.ndarray, _State]:
        """(action, next state) at measured eef pose ``pos``, ``rot``."""
        c = self.config
        grasp, place = np.array(s.grasp), np.array(s.place)
        targets = {"above": grasp + [0.0, 0.0, c.approach], "descend": grasp, "close": grasp,
                   "lift": np.array([grasp[0], grasp[1], s.carry_z]), "carry": np.array([place[0], place[1], s.carry_z]),
                   "lower": place, "open": place, "retreat": np.array([place[0], place[1], s.carry_z])}
        target = targets.get(s.phase, pos)
        action = np.zeros(7)
        action[:3] = np.clip((target - pos) * self.gain, -1.0, 1.0)
        rot_err = _rot_error(rot, _yaw_rotation(self._start_rot, s.yaw))
        action[3:6] = np.clip(2.0 * rot_err / ROT_SCALE, -1.0, 1.0)
        action[6] = 1.0 if s.phase in CLOSED else -1.0
        if s.phase == "descend" and s.rim:   # a rim grasp narrows the fingers on the way down, then holds them
            action[6] = 1.0 if s.steps < c.narrow_steps else 0.0
        if s.phase == "done":
            return action, s
        timed = {"close": c.close_steps, "open": c.open_steps}
        if s.phase in timed:
            finished = s.steps + 1 >= timed[s.phase]
        else:
            aligned = s.phase != "above" or np.linalg.norm(rot_err) < c.yaw_tol
            finished = (np.linalg.norm(target - pos) < c.reach_tol and aligned) or s.steps + 1 >= self._limit(s)
            if s.rim and s.phase == "lower" and not finished:   # set down: the held object rests on (or just above) its target
                gap = body_aabb(env.sim_env, s.obj)[0][2] - _target_box(env, s.target)[1][2]
                finished = -0.005 < gap < c.set_down_gap
        if finished:
            return action, replace(s, phase=PHASES[PHASES.index(s.phase) + 1], steps=0)
        return action, replace(s, steps=s.steps + 1)


def _centre_yaw(env, obj: str, size: np.ndarray, grasp: np.ndarray, base_yaw: float, turn0: float,
                closing: np.ndarray, attempt: int) -> float:
    """The eef yaw of a centre grasp at ``grasp`` (3,): the start yaw ``base_yaw`` turned by
    ``turn0`` (0, or 90 degrees when that fits the object between the fingers), or the nearest turn of it
    (15-degree steps, up to 45 either way) that keeps the object between the fingers and
    the hand clear of its neighbours (the palm reaches 10 cm either side on the closing
    axis: a tall can beside a flat box stops it short of the box). Attempt k takes the
    k-th free yaw; with none free, the unturned one."""
    axis0 = np.array([closing[0], closing[1]]) / max(np.hypot(closing[0], closing[1]), 1e-9)
    palm_z = grasp[2] + PALM_BOTTOM
    free = []
    for turn in (0, 1, -1, 2, -2, 3, -3):
        a = turn0 + turn * np.pi / 12
        u = _turned(axis0, a)
        if abs(u[0]) * size[0] + abs(u[1]) * size[1] > FINGER_SPAN:
            continue
        perp = np.array([-u[1], u[0]])
        palm = [grasp[:2] + u * o + perp * w for o in np.linspace(-PALM_HALF[0], PALM_HALF[0], 9)
                for w in (-PALM_HALF[1], 0.0, PALM_HALF[1])]
        if all(surface_height(env.sim_env, p, palm_z + 0.2, (obj,)) <= palm_z for p in palm):
            free.append(base_yaw + a)
    return free[attempt % len(free)] if free else base_yaw + turn0


def _rim_grasp(env, obj: str, centre: np.ndarray, size: np.ndarray, top: float, base_yaw: float,
               closing: np.ndarray, attempt: int, c: LiberoExpertConfig) -> tuple[np.ndarray, float]:
    """(grasp xy (2,), eef yaw) of a rim grasp of wide object ``obj``.

    Candidates: the closing axis at the start pose's, then turned by 22.5, 45, 67.5 and 90
    degrees either way; on each axis both sides, the one whose outer finger has more room
    from the other objects first. A candidate is free when nothing stands higher than the
    fingertips' closing height under the outer finger's footprint (a drawer's wall, a
    cabinet's top). Attempt k takes the k-th free candidate (a retry grasps elsewhere);
    with none free, the start axis on the roomier side."""
    tip = top - min(c.rim_depth, size[2] / 2) - FINGERTIP
    half = size[:2] / 2
    axis0 = np.array([closing[0], closing[1]]) / max(np.hypot(closing[0], closing[1]), 1e-9)
    free, fallback = [], None
    for turn in (0.0, 1, -1, 2, -2, 3, -3, 4):
        a = turn * np.pi / 8
        u = _turned(axis0, a)
        perp = np.array([-u[1], u[0]])
        reach = float(np.hypot(u[0] * half[0], u[1] * half[1])) - c.rim_inset   # an ellipse's radius along u
        room = {side: _clearance(env, obj, centre[:2] + u * (reach + FINGER_SPAN / 2) * side) for side in (1.0, -1.0)}
        for side in sorted(room, key=room.get, reverse=True):
            xy = centre[:2] + u * reach * side
            if fallback is None:
                fallback = (xy, base_yaw + a)
            outer = [xy + u * side * o + perp * w for o in OUTER_FINGER for w in (-0.012, 0.0, 0.012)]
            if all(surface_height(env.sim_env, p, top + c.approach, (obj,)) <= tip + BLOCK_TOL for p in outer):
                free.append((xy, base_yaw + a))
    return free[attempt % len(free)] if free else fallback


def _turned(v: np.ndarray, angle: float) -> np.ndarray:
    """(2,) vector ``v`` turned by ``angle`` (rad) about z."""
    return np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]]) @ v


def _clearance(env, obj: str, point: np.ndarray) -> float:
    """Horizontal distance (m) from ``point`` to the nearest box of the task's other
    objects and fixtures."""
    e = env.sim_env
    best = np.inf
    for name in env.task.movable():
        if name == obj:
            continue
        lo, hi = body_aabb(e, name)
        d = np.maximum(np.maximum(lo[:2] - point, point - hi[:2]), 0.0)
        best = min(best, float(np.hypot(*d)))
    return best


def _target_box(env, target: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(low, high, centre) of where an object is to go: another object's box, or a
    region's site (its centre, with the box of the fixture or object it belongs to)."""
    e = env.sim_env
    if target in e.obj_body_id:
        lo, hi = body_aabb(e, target)
        return lo, hi, (lo + hi) / 2
    site = e.object_sites_dict[target]
    centre = np.array(e.sim.data.get_site_xpos(site.name))
    owner = getattr(site, "parent_name", None) or target.rsplit("_", 2)[0]
    owner = next((n for n in e.obj_body_id if target.startswith(n + "_")), owner)
    if owner in e.obj_body_id:
        lo, hi = body_aabb(e, owner)
        return lo, hi, centre
    return centre, centre, centre


def _eef_pos(env) -> np.ndarray:
    e = env.sim_env
    return np.array(e.sim.data.site_xpos[e.robots[0].eef_site_id])


def _eef_rot(env) -> np.ndarray:
    e = env.sim_env
    return np.array(e.sim.data.site_xmat[e.robots[0].eef_site_id]).reshape(3, 3)


def _yaw(rot: np.ndarray) -> float:
    return float(np.arctan2(rot[1, 0], rot[0, 0]))


def _yaw_rotation(start: np.ndarray, yaw: float) -> np.ndarray:
    """The start orientation turned about world z to eef yaw ``yaw``."""
    d = yaw - _yaw(start)
    rz = np.array([[np.cos(d), -np.sin(d), 0], [np.sin(d), np.cos(d), 0], [0, 0, 1]])
    return rz @ start


def _rot_error(rot: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """(3,) axis-angle (world frame) that turns ``rot`` into ``goal``."""
    r = goal @ rot.T
    angle = float(np.arccos(np.clip((np.trace(r) - 1) / 2, -1.0, 1.0)))
    if angle < 1e-6:
        return np.zeros(3)
    axis = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]]) / (2 * np.sin(angle))
    return axis * angle
