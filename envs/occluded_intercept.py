"""TFP/OccludedIntercept-v0: tap a cover while a puck that slid under it is beneath the mark."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .a1.base import A1TaskEnv

PUCK_RADIUS = 0.02
PUCK_HALF_HEIGHT = 0.008
CHANNEL_X = 0.40            # m, nominal channel line (the puck slides along +y)
CHANNEL_JITTER = 0.01       # m, uniform, per episode
COVER_Y0 = -0.04            # m, the cover's entry edge (world y)
COVER_LEN = 0.36            # m, along y
COVER_HALF_X = 0.05         # m, half-width across the channel
COVER_HEIGHT = 0.05         # m, roof top above the table
COVER_WALL = 0.004          # m, wall and roof thickness
SPOT_HALF = 0.025           # m, half-side of the square mark on the roof
PUCK_MODEL_Y = -0.3         # m, the puck body's y in the model; its slide joint offsets it


@dataclass(frozen=True)
class InterceptTiming:
    """The episode's draws that set when the puck is under the mark.

    Attributes:
        speed: (low, high) puck speed (m/s), uniform.
        visible_time: (low, high) seconds from reset until the puck's leading edge
            enters the cover (from then on it is not observed), uniform (sets where it
            starts).
        spot_distance: (low, high) distance (m) of the mark's centre past the cover's
            entry edge, uniform.
        window: half-width (s) of the tap window about the time the puck's centre passes
            under the mark's centre.
    """

    speed: tuple[float, float] = (0.05, 0.10)
    visible_time: tuple[float, float] = (1.0, 1.5)
    spot_distance: tuple[float, float] = (0.10, 0.16)
    window: float = 0.2

    def __post_init__(self) -> None:
        for name in ("speed", "visible_time", "spot_distance"):
            lo, hi = getattr(self, name)
            if not (np.isfinite(lo) and np.isfinite(hi) and 0 < lo <= hi):
                raise ValueError(f"InterceptTiming.{name} must be (low, high) with 0 < low <= high, "
                                 f"got {getattr(self, name)!r}")
        if not (np.isfinite(self.window) and self.window > 0):
            raise ValueError(f"InterceptTiming.window must be > 0 seconds, got {self.window!r}")
        if self.spot_distance[1] + SPOT_HALF > COVER_LEN:
            raise ValueError(f"InterceptTiming.spot_distance must keep the mark on the {COVER_LEN} m cover, "
                             f"got {self.spot_distance!r}")

    def hidden_time(self, speed: float, spot_distance: float) -> float:
        """Seconds from the puck's leading edge entering the cover (it is no longer
        observed) to its centre under the mark's centre."""
        return (spot_distance + PUCK_RADIUS) / speed


class OccludedInterceptEnv(A1TaskEnv):
    """**Task Description:** a puck slides along a straight channel across the table (+y)
    at a constant speed and passes under an opaque cover, a tunnel with a square mark on
    its roof. Instruction: "tap the mark when the puck is under it". The robot must touch
    the mark while the hidden puck's centre is beneath the mark's centre, within
    +-0.2 s (``InterceptTiming.window``). The first contact with the cover is the tap:
    early, late or off the mark fails, and later contacts change nothing. Episodes last
    120 steps (6 s); no return home is asked for (after the tap nothing can change the
    outcome, so there is no "done" for an agent to remember).

    **Randomizations:** the puck's speed, uniform in [0.05, 0.10] m/s (a factor of two,
    so it must be measured); when it vanishes, 1.0-1.5 s after reset (it starts that far
    before the cover at that speed); the mark's distance past the cover's edge, uniform
    in [10, 16] cm (so it stays hidden 1.2-3.6 s before it is due); the channel's position across
    the table (+-1 cm); the arm's start pose (as the other A1 tasks).

    **Success Conditions:** the first contact between the robot and the cover is on the
    mark, at a time within 0.2 s of the puck's centre passing under the mark's centre.
    Read at every step from then on (reward 1.0 on each), and at the final step.

    **Memory Requirement:** the puck is observed (position only, no velocity) only while
    no part of it is under the cover: about the first second. Its speed can be estimated
    only from positions at known times (the dt the executor reports between queries),
    and when to tap depends on the physical time elapsed since it vanished: nothing in
    the observation changes while it is hidden. A belief that advances by the real
    elapsed interval can time the tap; one that counts queries cannot when queries come
    at irregular intervals, above all when the intervals differ between the visible and
    the hidden phase. The arm itself can carry memory (a policy could, say, move it at a
    speed set while the puck was visible); the task does not forbid that, it is a
    physical clock too.

    Reset option: ``speed`` (m/s, in [0.05, 0.10]) forces the puck's speed; the other draws
    are the seed's as without it.

    Observation (see ``A1TaskEnv``): ``proprio``, ``tcp_pose``; state modes:
    ``objects`` (1, 8) the puck's position, quaternion and a visibility flag, all zero
    while any part of it is under the cover; ``fixtures`` (2, 4) the cover's entry edge
    (its centre on the channel line at table height) and the mark's centre (on the roof),
    each with yaw 0. In rgb modes the cameras see a little more than the state row: the
    front camera sees the puck's tail in the tunnel mouth for 0.35-0.6 s after the row
    goes to zero, the wrist camera for at most 0.1 s, so the puck is hidden in the images
    for about 1.1-2.2 s before it is due (1.5-2.7 s in the state row; 12 held-out seeds,
    docs/tasks.md). A fast puck comes out of the far end after it has passed the mark,
    too late to time a tap by.

    ``info`` (privileged): ``success``, ``stage`` (0 puck visible, 1 hidden and not yet
    tapped, 2 tapped), ``events`` (``vanish`` the step the puck stops being observed, ``pass``
    the step its centre passes under the mark's centre, ``tap`` the first contact),
    ``object_poses`` (the puck's pose, hidden or not), ``puck_speed`` (m/s),
    ``pass_time`` (s after reset), ``tap_time`` (s, or None), ``tap_error`` (tap time
    minus pass time, s, or None), ``on_mark`` (whether the first contact was on the mark,
    or None) and ``failure_tag``: Exec - the first contact missed the mark; Target - it
    was on the mark but outside the window; Stage - no contact yet. With
    ``info="numeric"``: ``object_poses`` is (1, 7), and ``tap_time``, ``tap_error`` and
    ``on_mark`` are NaN until the tap (``on_mark`` 1.0 or 0.0 after).
    """

    n_objects = 1
    n_fixtures = 2
    default_control_mode = "ee_delta"
    observe_tcp = True
    event_names = ("vanish", "pass", "tap")
    valid_options = ("speed",)  # force the puck's speed (m/s, inside InterceptTiming.speed)
    timing: InterceptTiming = InterceptTiming()

    def _task_assets(self) -> str:
        return ('<material name="cover" rgba="0.35 0.37 0.4 1"/>'
                '<material name="mark" rgba="0.95 0.95 0.2 1"/>'
                '<material name="rail" rgba="0.7 0.7 0.72 1"/>'
                '<material name="puck" rgba="0.95 0.45 0.05 1"/>')

    def _task_xml(self) -> str:
        half_len, hx, h, t = COVER_LEN / 2, COVER_HALF_X, COVER_HEIGHT, COVER_WALL
        cover = [
            f'<geom name="cover_roof" type="box" pos="0 {half_len} {h - t}" size="{hx} {half_len} {t}"/>',
            f'<geom name="cover_wall_near" type="box" pos="{-hx + t} {half_len} {(h - 2 * t) / 2}" '
            f'size="{t} {half_len} {(h - 2 * t) / 2}"/>',
            f'<geom name="cover_wall_far" type="box" pos="{hx - t} {half_len} {(h - 2 * t) / 2}" '
            f'size="{t} {half_len} {(h - 2 * t) / 2}"/>',
        ]
        cover_xml = "".join(g.replace("<geom ", '<geom class="fixture" material="cover" ', 1) for g in cover)
        rails = "".join(
            f'<geom name="rail_{i}" type="box" pos="{s * (PUCK_RADIUS + 0.004)} 0 0.002" size="0.002 0.35 0.002" '
            f'material="rail" contype="0" conaffinity="0" group="2"/>' for i, s in enumerate((-1, 1)))
        return (f'<body name="channel" mocap="true" pos="{CHANNEL_X} 0 0">{rails}</body>'
                f'<body name="cover" mocap="true" pos="{CHANNEL_X} {COVER_Y0} 0">{cover_xml}</body>'
                f'<body name="mark" mocap="true" pos="{CHANNEL_X} 0 {h + 0.0005}">'
                f'<geom name="mark_geom" type="box" size="{SPOT_HALF} {SPOT_HALF} 0.0005" material="mark" '
                f'class="fixture"/></body>'
                f'<body name="puck" pos="{CHANNEL_X} {PUCK_MODEL_Y} {PUCK_HALF_HEIGHT + 0.001}">'
                f'<joint name="puck_slide" type="slide" axis="0 1 0" damping="0" frictionloss="0" armature="0"/>'
                f'<geom name="puck_geom" type="cylinder" size="{PUCK_RADIUS} {PUCK_HALF_HEIGHT}" material="puck" '
                f'mass="0.05" contype="0" conaffinity="0" group="2"/></body>')

    # ----------------------------------------------------------------- episode
    def _check_options(self, options: dict[str, Any]) -> None:
        if "speed" in options:
            v, (lo, hi) = options["speed"], self.timing.speed
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not lo <= float(v) <= hi:
                raise ValueError(f"option speed must be a number of m/s in [{lo}, {hi}], got {v!r}")

    def _init_episode(self, rng: np.random.Generator, options: dict[str, Any]) -> str:
        tm = self.timing
        self.channel_x = CHANNEL_X + float(rng.uniform(-CHANNEL_JITTER, CHANNEL_JITTER))
        self.puck_speed = float(rng.uniform(*tm.speed))  # drawn even when forced: later draws stay put
        if "speed" in options:
            self.puck_speed = float(options["speed"])
        visible_time = float(rng.uniform(*tm.visible_time))
        spot_distance = float(rng.uniform(*tm.spot_distance))
        self.mark_pos = np.array([self.channel_x, COVER_Y0 + spot_distance, COVER_HEIGHT])
        for body, pos in (("channel", (self.channel_x, 0.0, 0.0)), ("cover", (self.channel_x, COVER_Y0, 0.0)),
                          ("mark", (self.channel_x, self.mark_pos[1], COVER_HEIGHT + 0.0005))):
            self.data.mocap_pos[self.model.body_mocapid[self._bid(body)]] = pos
        # at t = 0 (after the reset's settle steps) the puck's leading edge is visible_time
        # seconds of travel before the cover's edge
        start_y = COVER_Y0 - PUCK_RADIUS - self.puck_speed * visible_time
        settle = self.config.settle_steps * self.config.control_dt
        jnt = self.model.joint("puck_slide")
        self._puck_qadr, self._puck_vadr = int(jnt.qposadr[0]), int(jnt.dofadr[0])
        self.data.qpos[self._puck_qadr] = start_y - self.puck_speed * settle - PUCK_MODEL_Y
        self.data.qvel[self._puck_vadr] = self.puck_speed
        self.pass_time = visible_time + tm.hidden_time(self.puck_speed, spot_distance)
        self.vanish_time = visible_time
        self._puck_bid = self._bid("puck")
        root = self.model.body_rootid[self.model.site_bodyid[self._tcp_site]]
        self._robot_body = self.model.body_rootid == root
        self._cover_geoms = {self._gid(n) for n in ("cover_roof", "cover_wall_near", "cover_wall_far")}
        self._mark_geom = self._gid("mark_geom")
        self.tap_time: float | None = None
        self.on_mark: bool | None = None
        self._vanished = False
        self._passed = False
        self._events: list[str] = []
        return "tap the mark when the puck is under it"

    @property
    def time(self) -> float:
        """Seconds since reset (privileged; never observed)."""
        return self._elapsed * self.config.control_dt

    def puck_position(self) -> np.ndarray:
        """(3,) the puck's centre (world), hidden or not."""
        return self.data.xpos[self._puck_bid].copy()

    def puck_visible(self) -> bool:
        """Whether no part of the puck is under the cover."""
        return bool(self.data.xpos[self._puck_bid][1] + PUCK_RADIUS < COVER_Y0)

    def _first_robot_contact(self) -> tuple[bool, bool]:
        """(the robot touches the cover or mark now, the touch is on the mark)."""
        pairs = self.data.contact.geom[: self.data.ncon]
        touch, mark = False, False
        for g1, g2 in pairs:
            for a, b in ((g1, g2), (g2, g1)):
                if (a in self._cover_geoms or a == self._mark_geom) and self._robot_body[self.model.geom_bodyid[b]]:
                    touch = True
                    mark = mark or a == self._mark_geom
        return touch, mark

    def _after_step(self) -> None:
        self._events = []
        if not self._vanished and not self.puck_visible():
            self._vanished = True
            self._events.append("vanish")
        if not self._passed and self.puck_position()[1] >= self.mark_pos[1]:
            self._passed = True
            self._events.append("pass")
        if self.tap_time is None:
            touch, mark = self._first_robot_contact()
            if touch:
                self.tap_time, self.on_mark = float(self.time), bool(mark)
                self._events.append("tap")

    def _task_info(self) -> dict[str, Any]:
        err = None if self.tap_time is None else self.tap_time - self.pass_time
        success = bool(err is not None and self.on_mark and abs(err) <= self.timing.window)
        if success:
            tag = None
        elif self.tap_time is None:
            tag = "Stage"
        elif not self.on_mark:
            tag = "Exec"
        else:
            tag = "Target"
        stage = 2 if self.tap_time is not None else (1 if self._vanished else 0)
        return {
            "success": success,
            "stage": stage,
            "events": list(self._events),
            "object_poses": {"puck": self.body_pose("puck")},
            "puck_speed": self.puck_speed,
            "pass_time": self.pass_time,
            "tap_time": self.tap_time,
            "tap_error": err,
            "on_mark": self.on_mark,
            "failure_tag": tag,
        }

    def _numeric_task_info(self, info: dict[str, Any]) -> dict[str, Any]:
        info["object_poses"] = info["object_poses"]["puck"][None]
        for key in ("tap_time", "tap_error", "on_mark"):
            info[key] = np.nan if info[key] is None else float(info[key])
        return info

    def _object_rows(self) -> np.ndarray:
        rows = np.zeros((1, 8))
        if self.puck_visible():
            rows[0, :7] = self.body_pose("puck")
            rows[0, 7] = 1.0
        return rows

    def _fixture_rows(self) -> np.ndarray:
        return np.array([[self.channel_x, COVER_Y0, 0.0, 0.0], [*self.mark_pos, 0.0]])

