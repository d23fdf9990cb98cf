"""TFP/CountingPickPlace-v0: put exactly N blocks into an opaque, lidded bin."""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

from .a1.base import A1TaskEnv
from .a1.start_support import StartSupportHome
from .inputs import is_int

BLOCK_HALF = 0.0175
MAX_BLOCKS = 6
TARGET_COUNTS: tuple[int, ...] = (1, 2, 3)
NUMBER_WORDS = {1: "one block", 2: "two blocks", 3: "three blocks"}
# The supply is one row along +x, packed from a fixed anchor: block j of M stands at
# ROW_START + j * ROW_PITCH. The expert always takes the row's far (free) end, so after k
# drops the row is exactly a fresh row of M - k blocks: the layout says nothing about k.
ROW_START = (0.25, 0.12)      # (x, y) of block 0, nearest the robot
ROW_PITCH = 0.05              # m between neighbouring block centres along x
ROW_JITTER = (0.003, 0.01)    # uniform +- (x, y) per block
YAW_JITTER = 0.3
BIN_NOMINAL = (0.37, -0.22)
BIN_JITTER = 0.01
BIN_HALF = (0.10, 0.06)       # interior half-extents (x, y)
BIN_HEIGHT = 0.12             # wall height
BIN_WALL = 0.006
OPENING_LEN = 0.065           # opening in the lid at the bin's near (-x) end, along x
OPENING_HALF_Y = 0.045
PARK_POS = np.array([-0.15, 0.0, -0.75 + BLOCK_HALF])  # under the table, out of view
MOVED_RADIUS = 0.03


class CountingPickPlaceEnv(A1TaskEnv):
    """**Task Description:** "put N blocks into the bin" (N stated in the instruction).
    Identical green blocks stand in a supply area; the bin is opaque, with a lid that
    leaves an opening at its near end and a floor that slopes away under the lid, so
    blocks dropped in slide out of sight of both cameras. The robot must drop exactly
    N blocks through the opening, return home with the gripper open and keep still until
    the episode ends (450 steps = 22.5 s).

    **Randomizations:** N uniform in {1, 2, 3}; the supply size M = N + U{1, 2, 3}
    (so M > N, at most 6), standing in one row along +x packed from a fixed anchor
    (5 cm pitch, each block jittered +-3 mm along the row and +-1 cm across it); block
    yaw (+-0.3 rad); bin position (+-1 cm); the arm's start joints (home +- 0.02 rad).
    Unused blocks are parked out of view and never observed. The expert takes the row's
    far end each time, so its choice is a function of what is visible (no arbitrary
    choice among identical blocks for a policy to average over), and after k drops the
    row looks like a fresh row of M - k blocks.

    **Success Conditions** (at the final step): exactly N blocks inside the bin, no block
    held, none knocked off the table, the gripper open and the arm at home and at rest.

    **Memory Requirement:** blocks in the bin are occluded and masked from the state
    observation, and M is random, so the number of blocks still visible does not tell how
    many were placed: from the first drop to the end the agent must count its drops
    (and, at home, remember that it has finished).

    Reset options (analysis and tests; evaluation sets none; each leaves the seed's other
    draws unchanged): ``n_target`` (N, one of 1, 2, 3), ``n_supply`` (M, in (N, 6]) and
    ``blocks_in_bin`` (blocks already in the bin at the start, in [0, 6 - M]). Each must
    be an integer (``int`` or a NumPy integer): a bool, float or str is a ValueError.

    Observation ``objects``: the visible blocks (not in the bin), sorted by (x, y), in
    rows 0..k-1 with flag 1, zero rows after; no identities, no count of hidden blocks.
    ``fixtures``: the bin centre and yaw.

    ``info`` (privileged): ``stage`` (blocks in the bin), ``n_target``, ``n_supply``,
    ``in_bin``, ``events`` (``grasp:<block>``, ``release:<block>``, ``place:<block>:bin``,
    ``subgoal:<count>``), ``object_poses``, ``success``, ``failure_tag`` (if the episode
    ended now: Exec - a block off the table, tipped outside the bin, or held at the end;
    Repeat - more than N in the bin; Target - a block left outside both supply and bin;
    Stage - fewer than N in the bin, or the arm not back home).
    With ``info="numeric"`` (see ``A1TaskEnv``): ``events`` flags ``event_names``,
    ``object_poses`` is (6, 7), row i for ``block_i``, zeros (no valid quaternion) for
    blocks not in the episode, ``failure_tag`` a code.
    """

    n_objects = MAX_BLOCKS
    #: block bodies in the scene (the unused ones parked out of view)
    n_blocks = MAX_BLOCKS
    n_fixtures = 1
    valid_options = ("n_target", "n_supply", "blocks_in_bin")
    event_names = (*(f"{kind}:block_{i}" for kind in ("grasp", "release") for i in range(MAX_BLOCKS)),
                   *(f"place:block_{i}:bin" for i in range(MAX_BLOCKS)),
                   *(f"subgoal:{k}" for k in range(1, MAX_BLOCKS + 1)))

    def _task_assets(self) -> str:
        return ('<material name="bin" rgba="0.25 0.3 0.35 1"/>'
                '<material name="block" rgba="0.15 0.7 0.2 1"/>')

    def _task_xml(self) -> str:
        hx, hy = BIN_HALF
        t, h = BIN_WALL, BIN_HEIGHT
        far_lid_len = 2 * hx - OPENING_LEN
        slope_drop = 0.06
        slope_angle = float(np.arctan2(slope_drop, 2 * hx))
        side_w = hy - OPENING_HALF_Y
        geoms = [
            # walls (x: near/far, y: sides)
            f'<geom name="bin_wall_near" type="box" pos="{-hx - t} 0 {h / 2}" size="{t} {hy + 2 * t} {h / 2}"/>',
            f'<geom name="bin_wall_far" type="box" pos="{hx + t} 0 {h / 2}" size="{t} {hy + 2 * t} {h / 2}"/>',
            f'<geom name="bin_wall_left" type="box" pos="0 {hy + t} {h / 2}" size="{hx} {t} {h / 2}"/>',
            f'<geom name="bin_wall_right" type="box" pos="0 {-hy - t} {h / 2}" size="{hx} {t} {h / 2}"/>',
            # lid: over the far part, plus side strips beside the opening
            f'<geom name="bin_lid" type="box" pos="{hx - far_lid_len / 2} 0 {h + t}" '
            f'size="{far_lid_len / 2 + t} {hy + 2 * t} {t}"/>',
            f'<geom name="bin_lid_l" type="box" pos="{-hx + OPENING_LEN / 2} {hy - side_w / 2} {h + t}" '
            f'size="{OPENING_LEN / 2 + t} {side_w / 2 + t} {t}"/>',
            f'<geom name="bin_lid_r" type="box" pos="{-hx + OPENING_LEN / 2} {-hy + side_w / 2} {h + t}" '
            f'size="{OPENING_LEN / 2 + t} {side_w / 2 + t} {t}"/>',
            # sloped floor: high under the opening, low at the far end
            f'<geom name="bin_floor" type="box" pos="0 0 {slope_drop / 2 + 0.004}" '
            f'size="{hx / np.cos(slope_angle)} {hy} 0.004" euler="0 {slope_angle:.5f} 0" friction="0.05 0.005 0.0001" priority="1"/>',
        ]
        body = ('<body name="bin" mocap="true">' +
                "".join(g.replace("<geom ", '<geom class="fixture" material="bin" ', 1) for g in geoms) +
                "</body>")
        blocks = [f'<body name="block_{i}" pos="{-0.15 + 0.05 * i} 0.4 {BLOCK_HALF}">'
                  f'<freejoint name="block_{i}_joint"/>'
                  f'<geom name="block_{i}_geom" type="box" size="{BLOCK_HALF} {BLOCK_HALF} {BLOCK_HALF}" '
                  f'material="block" mass="0.05" class="prop"/></body>' for i in range(self.n_blocks)]
        return body + "\n" + "\n".join(blocks)

    # ----------------------------------------------------------------- episode
    def _check_options(self, options: dict[str, Any]) -> None:
        expected = {"n_target": f"one of {TARGET_COUNTS}", "n_supply": f"in (n_target, {MAX_BLOCKS}]",
                    "blocks_in_bin": f"in [0, {MAX_BLOCKS} - n_supply]"}
        for name, valid in expected.items():
            if name in options and not is_int(options[name]):
                raise ValueError(f"option {name} must be an integer {valid}, got {options[name]!r}")
        if "n_target" in options and options["n_target"] not in TARGET_COUNTS:
            raise ValueError(f"option n_target must be one of {TARGET_COUNTS}, got {options['n_target']!r}")

    def _init_episode(self, rng: np.random.Generator, options: dict[str, Any]) -> str:
        # Draw everything first, in a fixed order, so options never shift the stream.
        n_target = int(rng.choice(TARGET_COUNTS))
        extra = int(rng.integers(1, 4))
        row_jitter = rng.uniform(-1.0, 1.0, size=(MAX_BLOCKS, 2)) * np.array(ROW_JITTER)
        yaws = rng.uniform(-YAW_JITTER, YAW_JITTER, size=MAX_BLOCKS)
        bin_xy = np.array(BIN_NOMINAL) + rng.uniform(-BIN_JITTER, BIN_JITTER, size=2)

        n_target = int(options.get("n_target", n_target))
        if n_target not in TARGET_COUNTS:
            raise ValueError(f"option n_target must be one of {TARGET_COUNTS}, got {n_target}")
        n_supply = int(options.get("n_supply", min(n_target + extra, MAX_BLOCKS)))
        n_in_bin = int(options.get("blocks_in_bin", 0))
        if not n_target < n_supply <= MAX_BLOCKS:
            raise ValueError(f"option n_supply must be in ({n_target}, {MAX_BLOCKS}] for n_target="
                             f"{n_target}, got {n_supply}")
        if n_in_bin < 0 or n_supply + n_in_bin > MAX_BLOCKS:
            raise ValueError(f"option blocks_in_bin must be in [0, {MAX_BLOCKS - n_supply}] with "
                             f"n_supply={n_supply}, got {n_in_bin}")
        self.n_target, self.n_supply = n_target, n_supply
        self.bin_pos = np.array([bin_xy[0], bin_xy[1], 0.0])
        self.data.mocap_pos[self.model.body_mocapid[self._bid("bin")]] = self.bin_pos

        self.blocks = [f"block_{i}" for i in range(self.n_blocks)]
        self.active = self.blocks[: n_supply + n_in_bin]
        self.start_xy: dict[str, np.ndarray] = {}
        for i, block in enumerate(self.blocks):
            gid = self._gid(f"{block}_geom")
            if i < n_supply:
                xy = np.array(ROW_START) + np.array([i * ROW_PITCH, 0.0]) + row_jitter[i]
                self.set_free_body_pose(block, np.array([xy[0], xy[1], BLOCK_HALF]), yaws[i])
                self.start_xy[block] = xy
            elif i < n_supply + n_in_bin:  # pre-placed at the far, covered end of the bin
                self.set_free_body_pose(block, self.bin_slot(i - n_supply), 0.0)
            else:
                self.set_free_body_pose(block, PARK_POS + np.array([0.0, 0.05 * i, 0.0]), 0.0)
            self.model.geom_group[gid] = 2 if block in self.active else 5  # group 5 is never drawn
        self._start_tracking()
        return f"put {NUMBER_WORDS[n_target]} into the bin"

    def _start_tracking(self) -> None:
        """Per-episode bookkeeping of ``_after_step``: no block held or in the bin yet."""
        self._block_gids = {b: self._gid(f"{b}_geom") for b in self.blocks}
        self._held = {b: False for b in self.blocks}
        self._was_in_bin = {b: False for b in self.blocks}
        self._events: list[str] = []
        self.stage = 0

    def bin_slot(self, k: int) -> np.ndarray:
        """Where the ``blocks_in_bin`` option's k-th block starts: the bin's far, covered end (3,)."""
        return self.bin_pos + np.array([BIN_HALF[0] - BLOCK_HALF - 0.004, (k - 1) * 0.038, 0.04])

    def _shift_layout(self, shift: np.ndarray) -> None:
        self.bin_pos[:2] += shift
        self.shift_body("bin", shift)
        for block in self.active:
            self.shift_body(block, shift)
            if block in self.start_xy:
                self.start_xy[block] = self.start_xy[block] + shift

    def in_bin(self, block: str) -> bool:
        p = self.data.xpos[self._bid(block)] - self.bin_pos
        return bool(abs(p[0]) < BIN_HALF[0] and abs(p[1]) < BIN_HALF[1] and p[2] < BIN_HEIGHT)

    def supply_blocks(self) -> list[str]:
        """Active blocks outside the bin (what the agent can see)."""
        return [b for b in self.active if not self.in_bin(b)]

    def next_block(self) -> str:
        """The block the expert takes next: the visible block farthest along the row (+x)."""
        blocks = self.supply_blocks()
        if not blocks:
            raise ValueError("no block left outside the bin")
        return max(blocks, key=lambda b: float(self.data.xpos[self._bid(b)][0]))

    def _after_step(self) -> None:
        self._events = []
        for b in self.active:
            left, right = self.touching_pads(self._block_gids[b])
            held = left and right
            if held and not self._held[b]:
                self._events.append(f"grasp:{b}")
            if self._held[b] and not held:
                self._events.append(f"release:{b}")
            self._held[b] = held
            inside = self.in_bin(b)
            if inside and not self._was_in_bin[b]:
                self._events.append(f"place:{b}:bin")
            self._was_in_bin[b] = inside
        count = sum(self._was_in_bin[b] for b in self.active)
        if count != self.stage:
            if count > self.stage:
                self._events.append(f"subgoal:{count}")
            self.stage = count

    def _task_info(self) -> dict[str, Any]:
        count = self.stage
        outside = [b for b in self.active if not self._was_in_bin[b]]
        fallen = any(self.data.xpos[self._bid(b)][2] < -0.02 for b in outside)
        tipped = any(abs(self.data.xmat[self._bid(b)].reshape(3, 3)[2, 2]) < 0.9 for b in outside)
        held = any(self._held.values())
        moved = any(not self._held[b] and b in self.start_xy
                    and np.linalg.norm(self.data.xpos[self._bid(b)][:2] - self.start_xy[b]) > MOVED_RADIUS
                    for b in outside)
        success = count == self.n_target and not fallen and not held and self.arm_at_home()
        if success:
            tag = None
        elif fallen or tipped or held:
            tag = "Exec"
        elif count > self.n_target:
            tag = "Repeat"
        elif moved:
            tag = "Target"
        else:
            tag = "Stage"
        return {
            "success": bool(success),
            "stage": int(count),
            "in_bin": int(count),
            "n_target": int(self.n_target),
            "n_supply": int(self.n_supply),
            "events": list(self._events),
            "object_poses": {b: self.body_pose(b) for b in self.active},
            "failure_tag": tag,
        }

    def _numeric_task_info(self, info: dict[str, Any]) -> dict[str, Any]:
        poses = np.zeros((self.n_blocks, 7))
        for i, block in enumerate(self.blocks):
            if block in info["object_poses"]:
                poses[i] = info["object_poses"][block]
        info["object_poses"] = poses
        return info

    def _object_rows(self) -> np.ndarray:
        rows = np.zeros((self.n_objects, 8))
        visible = [self.body_pose(b) for b in self.supply_blocks()][: self.n_objects]
        visible.sort(key=lambda p: (round(float(p[0]), 4), round(float(p[1]), 4)))
        for i, pose in enumerate(visible):
            rows[i, :7] = pose
            rows[i, 7] = 1.0
        return rows

    def _fixture_rows(self) -> np.ndarray:
        return np.array([[*self.bin_pos, 0.0]])

    @property
    def drop_point(self) -> np.ndarray:
        """Centre of the lid opening at lid height (world, (3,))."""
        return self.bin_pos + np.array([-BIN_HALF[0] + OPENING_LEN / 2, 0.0, BIN_HEIGHT + 2 * BIN_WALL])


class CountingPickPlaceV1Env(CountingPickPlaceEnv):
    """**Task Description:** ``TFP/CountingPickPlace-v0`` with the end-effector action
    interface by default: ``control_mode="ee_delta"`` (TCP target deltas + gripper, see
    ``A1TaskEnv``; ``control_mode="joint_pos"`` gives v0's joint targets). "put N blocks
    into the bin": drop exactly N of the supply blocks through the opening of the opaque,
    lidded bin, return home with the gripper open and keep still until the episode ends
    (450 steps = 22.5 s).

    **Randomizations:** as v0: N uniform in {1, 2, 3}; the supply size M = N + U{1, 2, 3}
    (at most 6) in one row packed from a fixed anchor (5 cm pitch, +-3 mm along and
    +-1 cm across the row per block); block yaw (+-0.3 rad); bin position (+-1 cm); the
    arm's start pose (home joints +- 0.02 rad, in ``ee_delta`` mode straightened to point
    the gripper down).

    **Success Conditions:** as v0 (at the final step): exactly N blocks inside the bin, no
    block held, none knocked off the table, the gripper open and the arm at home and at
    rest.

    **Memory Requirement:** as v0: blocks in the bin are hidden and M is random, and the
    expert takes the row's far end each time, so the remaining row looks like a fresh row
    of fewer blocks (its blocks are never touched: they stay where they stood, inside a
    fresh row's jitter); from the first drop to the end the agent must count its drops
    and, at home, remember that it has finished. The visible count is only partly
    uninformative: given N, a fresh row holds N+1 to N+3 blocks and a finished one 1 to 3,
    so the count alone tells a start from a finished state in about 83% of episodes
    (always for N = 3); the rows' geometry adds nothing to that.

    Options, observation and ``info`` are v0's (see ``CountingPickPlaceEnv``).

    **Leaks through the robot**, as ``TFP/ObjectSwap-v1``: in ``ee_delta`` mode
    ``tcp_command - tcp_pose`` is 0 at every start and about -0.5 mm after any motion
    (held-out accuracy 1.00 over 60 episodes, ``analysis/tells.py``).
    """

    default_control_mode = "ee_delta"
    observe_tcp = True


# CountingPickPlace-v2: a feeder keeps the row at its start length.
V2_SUPPLY = (2, 3, 4)          # the row's length M, uniform, independent of N
V2_MAX_ROW = 5                 # the longest row an option may ask for
V2_BODIES = 10                 # M + N + spares for a policy that drops too many
FEED_CLEAR_BLOCK = 0.04        # m (xy): no other block this close to the slot
FEED_CLEAR_TCP = 0.12          # m (xy): nor the gripper


class CountingPickPlaceV2Env(StartSupportHome, CountingPickPlaceV1Env):
    """**Task Description:** "put N blocks into the bin": ``TFP/CountingPickPlace-v1``'s
    task and scene (drop exactly N blocks through the opening of the opaque, lidded bin,
    return home with the gripper open and keep still until the episode ends, 450 steps =
    22.5 s), with a feeder that keeps the supply row at its start length, and nothing left
    in the robot's state that tells "not started" from "done".

    **Randomizations:** N uniform in {1, 2, 3}; the row's length M uniform in {2, 3, 4},
    independent of N; each slot's jitter (+-3 mm along and +-1 cm across the row) and yaw
    (+-0.3 rad), for the start's blocks and for every block the feeder brings; bin position
    (+-1 cm); the arm's start pose (v1's) and the start's gripper command (uniform in
    [0, 0.2], 0 fully open).

    **Success Conditions** (at the final step): exactly N blocks inside the bin, no block
    held, none knocked off the table, and the arm at home in the start support
    (``StartSupportHome``: the commands in force inside the reset's home box and gripper
    range, the arm on them and at rest).

    **Memory Requirement:** blocks in the bin are hidden, and once a block is in the bin
    the feeder puts a fresh block in the slot it was taken from (slot position plus a
    fresh draw of the start's jitter and yaw) as soon as the slot is clear (no block within
    4 cm, the gripper more than 12 cm away); the robot is far off at the bin by then. So the
    scene after k drops is a fresh row of M blocks for every k: nothing but the count of
    drops tells the agent how many remain, from the first drop to the end. v1 left the
    row shorter by one per drop, so the visible count told a start from a finished state
    in about 83% of episodes, and its ``tcp_command`` (observed in v1, not here) carried
    joint friction's tracking residual (``analysis/tells.py``; v1 stays registered for its
    entries).

    Reset options: ``n_target`` (one of 1, 2, 3), ``n_supply`` (M, in [1, 5]) and
    ``blocks_in_bin`` (in [0, 3]); integers, as v0's. Observation: v1's without
    ``tcp_command``. ``info``: v0's (``object_poses`` has a row per body, 10, in the
    numeric form), plus ``fed`` (blocks the feeder has brought) and the event
    ``feed:<block>``.
    """

    n_blocks = V2_BODIES
    valid_options = ("n_target", "n_supply", "blocks_in_bin")
    event_names = (*(f"{kind}:block_{i}" for kind in ("grasp", "release") for i in range(V2_BODIES)),
                   *(f"place:block_{i}:bin" for i in range(V2_BODIES)),
                   *(f"feed:block_{i}" for i in range(V2_BODIES)),
                   *(f"subgoal:{k}" for k in range(1, V2_BODIES + 1)))

    def _check_options(self, options: dict[str, Any]) -> None:
        bounds = {"n_target": TARGET_COUNTS, "n_supply": tuple(range(1, V2_MAX_ROW + 1)),
                  "blocks_in_bin": (0, 1, 2, 3)}
        for name, valid in bounds.items():
            if name in options and (not is_int(options[name]) or options[name] not in valid):
                raise ValueError(f"option {name} must be an integer in {list(valid)}, got {options[name]!r}")

    def _init_episode(self, rng: np.random.Generator, options: dict[str, Any]) -> str:
        # Every draw first, in a fixed order, so options never shift the stream.
        n_target = int(rng.choice(TARGET_COUNTS))
        n_supply = int(rng.choice(V2_SUPPLY))
        jitter = rng.uniform(-1.0, 1.0, size=(V2_BODIES, 2)) * np.array(ROW_JITTER)
        yaws = rng.uniform(-YAW_JITTER, YAW_JITTER, size=V2_BODIES)
        bin_xy = np.array(BIN_NOMINAL) + rng.uniform(-BIN_JITTER, BIN_JITTER, size=2)

        self.n_target = int(options.get("n_target", n_target))
        self.n_supply = int(options.get("n_supply", n_supply))
        n_in_bin = int(options.get("blocks_in_bin", 0))
        self.bin_pos = np.array([bin_xy[0], bin_xy[1], 0.0])
        self.data.mocap_pos[self.model.body_mocapid[self._bid("bin")]] = self.bin_pos
        self.row_anchor = np.array(ROW_START, dtype=float)
        self._draws = (jitter, yaws)

        self.blocks = [f"block_{i}" for i in range(V2_BODIES)]
        self.start_xy: dict[str, np.ndarray] = {}
        self.slot_of: dict[str, int] = {}
        for i, block in enumerate(self.blocks):
            self.set_free_body_pose(block, PARK_POS + np.array([0.0, 0.05 * i, 0.0]), 0.0)
            self.model.geom_group[self._gid(f"{block}_geom")] = 5  # never drawn
        self.active: list[str] = []
        self._spare = list(self.blocks)
        self._draw_index = 0
        for slot in range(self.n_supply):
            self._place_in_slot(slot)
        for k in range(n_in_bin):  # pre-placed at the far, covered end of the bin
            block = self._spare.pop(0)
            self.set_free_body_pose(block, self.bin_slot(k), 0.0)
            self.model.geom_group[self._gid(f"{block}_geom")] = 2
            self.active.append(block)
        self._start_tracking()
        self._empty_slots: list[int] = []
        self.fed = 0
        return f"put {NUMBER_WORDS[self.n_target]} into the bin"

    def slot_xy(self, slot: int) -> np.ndarray:
        """The nominal (x, y) of row slot ``slot`` (2,), before its jitter."""
        return self.row_anchor + np.array([slot * ROW_PITCH, 0.0])

    def _place_in_slot(self, slot: int) -> str:
        """Bring the next spare block to ``slot``, with the next of the reset's draws."""
        jitter, yaws = self._draws
        block = self._spare.pop(0)
        xy = self.slot_xy(slot) + jitter[self._draw_index]
        self.set_free_body_pose(block, np.array([xy[0], xy[1], BLOCK_HALF]), float(yaws[self._draw_index]))
        self._draw_index += 1
        self.model.geom_group[self._gid(f"{block}_geom")] = 2
        self.active.append(block)
        self.start_xy[block] = xy
        self.slot_of[block] = slot
        return block

    def _shift_layout(self, shift: np.ndarray) -> None:
        super()._shift_layout(shift)
        self.row_anchor = self.row_anchor + shift

    def _slot_clear(self, slot: int) -> bool:
        xy = self.slot_xy(slot)
        if np.linalg.norm(self.tcp_pose()[:2] - xy) < FEED_CLEAR_TCP:
            return False
        return all(np.linalg.norm(self.data.xpos[self._bid(b)][:2] - xy) >= FEED_CLEAR_BLOCK
                   for b in self.active if not self._was_in_bin[b])

    def _after_step(self) -> None:
        before = {b for b in self.active if self._was_in_bin[b]}
        super()._after_step()
        for b in self.active:
            if self._was_in_bin[b] and b not in before and b in self.slot_of:
                self._empty_slots.append(self.slot_of.pop(b))
        fed = []
        for slot in list(self._empty_slots):
            if self._spare and self._slot_clear(slot):
                self._empty_slots.remove(slot)
                fed.append(self._place_in_slot(slot))
        if fed:
            mujoco.mj_forward(self.model, self.data)
            self._good_qpos[:] = self.data.qpos
            self._good_qvel[:] = self.data.qvel
            self._held.update({b: False for b in fed})
            self._events += [f"feed:{b}" for b in fed]
            self.fed += len(fed)

    def _task_info(self) -> dict[str, Any]:
        info = super()._task_info()
        info["fed"] = int(self.fed)
        return info
