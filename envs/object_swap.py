"""TFP/ObjectSwap-v0 and -v1: swap two blocks using a buffer pad, then stop.

v0 (``ObjectSwapEnv``) is kept for its committed leaderboard entries; v1
(``ObjectSwapV1Env``) replaces it: its start and end states share one distribution.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .a1.base import A1TaskEnv
from .a1.expert import wrap_quarter_turn, yaw_of_quat
from .a1.start_support import StartSupportHome

BLOCK_HALF = 0.0175
PAD_NAMES: tuple[str, ...] = ("pad_a", "pad_b", "pad_buffer")
PAD_NOMINAL: dict[str, tuple[float, float]] = {
    "pad_a": (0.36, 0.15), "pad_b": (0.36, -0.15), "pad_buffer": (0.46, 0.0)}
BLOCKS: tuple[str, ...] = ("red_block", "blue_block")
PAD_JITTER = 0.01       # m, per-episode pad offset (uniform, each axis)
PLACE_JITTER = 0.01     # m, block offset on its pad (uniform, each axis)
YAW_JITTER = 0.35       # rad, block yaw (uniform)
ON_PAD_RADIUS = 0.03    # m, block centre within this of a pad centre counts as on it


def sample_block_offset(rng: np.random.Generator) -> tuple[np.ndarray, float]:
    """A block's xy offset on its pad (2,) and its yaw, as drawn at reset.

    The expert draws its placement targets from this same function, so a swapped end
    state and a start state come from the same distribution.
    """
    return rng.uniform(-PLACE_JITTER, PLACE_JITTER, size=2), float(rng.uniform(-YAW_JITTER, YAW_JITTER))


@dataclass(frozen=True)
class BlockPlacement:
    """How a block stands on its pad in ``TFP/ObjectSwap-v1``: the offset (x, y) of its
    centre from the pad centre and its yaw (folded into the cube's quarter-turn symmetry).

    Each offset axis is ``uniform(-offset, offset) + uniform(-offset_blur, offset_blur)``
    and the yaw ``uniform(-yaw, yaw) + uniform(-yaw_blur, yaw_blur)``: a trapezoidal density
    that falls to zero at the support's edge, so the expert's placements, drawn the same
    way and landing within ~0.5 mm and ~0.006 rad of where it aims, stay inside the support
    and share the start distribution, edges included.

    Attributes:
        offset, offset_blur: half-widths (m), >= 0, offset > 0.
        yaw, yaw_blur: half-widths (rad), >= 0, yaw > 0, yaw + yaw_blur < pi/4.
    """

    offset: float = 0.010
    offset_blur: float = 0.002
    yaw: float = 0.30
    yaw_blur: float = 0.05

    def __post_init__(self) -> None:
        for name in ("offset", "offset_blur", "yaw", "yaw_blur"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or v < 0:
                raise ValueError(f"BlockPlacement.{name} must be a finite number >= 0, got {v!r}")
        if self.offset == 0 or self.yaw == 0:
            raise ValueError(f"BlockPlacement.offset and .yaw must be > 0, got {self.offset!r}, {self.yaw!r}")
        if self.yaw + self.yaw_blur >= np.pi / 4:
            raise ValueError(f"BlockPlacement yaw + yaw_blur must be < pi/4 (a cube's symmetry), got "
                             f"{self.yaw + self.yaw_blur!r}")

    @property
    def offset_support(self) -> float:
        """Largest |offset| on each axis (m): offset + offset_blur."""
        return self.offset + self.offset_blur

    @property
    def yaw_support(self) -> float:
        """Largest |yaw| (rad): yaw + yaw_blur."""
        return self.yaw + self.yaw_blur

    def sample(self, rng: np.random.Generator) -> tuple[np.ndarray, float]:
        """An offset (2,) and a yaw, drawn from ``rng``."""
        off = rng.uniform(-self.offset, self.offset, size=2) + rng.uniform(-self.offset_blur, self.offset_blur, size=2)
        yaw = rng.uniform(-self.yaw, self.yaw) + rng.uniform(-self.yaw_blur, self.yaw_blur)
        return off, float(yaw)

    def contains(self, offset: np.ndarray, yaw: float) -> bool:
        """Whether an offset (2,) and a yaw (any, folded here) lie inside the support."""
        return bool(np.all(np.abs(offset) <= self.offset_support)
                    and abs(wrap_quarter_turn(yaw)) <= self.yaw_support)


class ObjectSwapEnv(A1TaskEnv):
    """**Task Description:** a red and a blue block stand on two identical pads (A, B);
    a third, empty buffer pad stands between them. Instruction: "swap the red block and
    the blue block". The robot must move one block to the buffer, the other onto the
    freed pad, the first onto the other freed pad, return home with the gripper open,
    and then keep still until the episode ends (450 steps = 22.5 s).

    **Randomizations:** which block starts on which pad (fair coin); pad positions
    (+-1 cm each axis); each block's offset on its pad (+-1 cm) and yaw (+-0.35 rad);
    the arm's start joints (home +- 0.02 rad).

    **Success Conditions** (at the final step): each block rests on the pad where the
    other started (centre within 3 cm, not held, not tipped), the gripper is open, the
    arm is at home (every joint within 0.1 rad) and at rest. Only the final state counts:
    swapping back fails, and so does a block moved after the swap that does not end on its
    swapped pad (a block picked up and put back there does not fail the episode).

    **Memory Requirement:** the swapped end state is meant to be itself a valid start
    state (the start assignment is random), so from the first query to the last the agent
    must remember whether the swap has been done; mid-task, which pad each block came from.

    **This version leaks; ``TFP/ObjectSwap-v1`` replaces it** (v0 stays registered,
    unchanged, for its committed leaderboard entries). A reset puts each block within
    1.0 cm of its pad centre on each axis, success accepts 3 cm, and the expert's final
    placements spread to 1.6 cm (its joint targets sag under gravity): 7 of 24 expert end
    states had a block outside the start support against 0 of 200 resets, and the rule
    "an offset above 1 cm or |yaw| above 0.35 rad means done" told end from start 72% of
    the time (on 150 held-out seeds: 33% of end states outside, and a cross-validated
    classifier on the largest offset and yaw right 64% of the time), so a reactive policy
    can partly tell "not started" from "done", and an agent can succeed by leaving such a
    note in the scene. The expert also picks its first block by a coin.

    ``info`` (privileged, for analysis only): ``stage`` (0 start, 1 first block on the
    buffer, 2 second block moved, 3 swapped), ``events`` (``grasp:<block>``,
    ``release:<block>``, ``place:<block>:<pad>``, ``subgoal:<stage>``), ``object_poses``,
    ``start_pads``, ``swapped``, ``success``, ``failure_tag`` (the tag if the episode
    ended now: Exec - a block off every pad and not held, or tipped; Repeat - a block
    moved after the swap was complete; Target - a block placed on a pad that is not the
    next one in the swap; Stage - the swap is incomplete or the arm is not back home).
    With ``info="numeric"`` (see ``A1TaskEnv``): ``events`` flags ``event_names``,
    ``object_poses`` is (2, 7) in ``BLOCKS`` order (red, blue), ``start_pads`` (2,) the
    index in ``PAD_NAMES`` of each block's start pad, ``failure_tag`` a code.
    """

    n_objects = 2
    n_fixtures = 3
    valid_options = ("red_on",)  # "pad_a" or "pad_b": force the start assignment
    event_names = (*(f"{kind}:{b}" for kind in ("grasp", "release") for b in BLOCKS),
                   *(f"place:{b}:{p}" for b in BLOCKS for p in PAD_NAMES), "subgoal:1", "subgoal:2", "subgoal:3")

    def _task_assets(self) -> str:
        return ('<material name="pad" rgba="0.85 0.85 0.8 1"/>'
                '<material name="buffer" rgba="0.9 0.8 0.3 1"/>')

    def _task_xml(self) -> str:
        h = BLOCK_HALF
        out = []
        for name in PAD_NAMES:
            mat = "buffer" if name == "pad_buffer" else "pad"
            out.append(f'<body name="{name}" mocap="true" pos="0 0 0.0005">'
                       f'<geom name="{name}_geom" type="box" size="0.035 0.035 0.0005" material="{mat}" '
                       f'contype="0" conaffinity="0" group="2"/></body>')
        for name, rgba in zip(BLOCKS, ("0.85 0.1 0.1 1", "0.1 0.2 0.85 1")):
            out.append(f'<body name="{name}" pos="0 0 {h}"><freejoint name="{name}_joint"/>'
                       f'<geom name="{name}_geom" type="box" size="{h} {h} {h}" rgba="{rgba}" mass="0.05" '
                       f'class="prop"/></body>')
        return "\n".join(out)

    # ----------------------------------------------------------------- episode
    def _check_options(self, options: dict[str, Any]) -> None:
        red_on = options.get("red_on", "pad_a")
        if not (isinstance(red_on, str) and red_on in ("pad_a", "pad_b")):
            raise ValueError(f"option red_on must be 'pad_a' or 'pad_b', got {red_on!r}")

    def _init_episode(self, rng: np.random.Generator, options: dict[str, Any]) -> str:
        self.pad_pos: dict[str, np.ndarray] = {}
        for name in PAD_NAMES:
            xy = np.array(PAD_NOMINAL[name]) + rng.uniform(-PAD_JITTER, PAD_JITTER, size=2)
            self.pad_pos[name] = np.array([xy[0], xy[1], 0.0])
            self.data.mocap_pos[self.model.body_mocapid[self._bid(name)]] = (xy[0], xy[1], 0.0005)
        red_first = bool(rng.integers(2))
        if "red_on" in options:
            red_first = options["red_on"] == "pad_a"
        self.start_pads = {"red_block": "pad_a" if red_first else "pad_b",
                           "blue_block": "pad_b" if red_first else "pad_a"}
        for block, pad in self.start_pads.items():
            off, yaw = self.sample_block_offset(rng)
            p = self.pad_pos[pad]
            self.set_free_body_pose(block, np.array([p[0] + off[0], p[1] + off[1], BLOCK_HALF]), yaw)
        self._block_gids = {b: self._gid(f"{b}_geom") for b in BLOCKS}
        self._held = {b: False for b in BLOCKS}
        self._on = dict(self.start_pads)
        self.stage = 0
        self._first_block: str | None = None
        self._repeat = False
        self._target_error = False
        self._events: list[str] = []
        return "swap the red block and the blue block"

    def _shift_layout(self, shift: np.ndarray) -> None:
        for name in PAD_NAMES:
            self.pad_pos[name][:2] += shift
            self.shift_body(name, shift)
        for block in BLOCKS:
            self.shift_body(block, shift)

    def _pad_under(self, block: str) -> str | None:
        pos = self.data.xpos[self._bid(block)]
        if pos[2] > BLOCK_HALF + 0.006:
            return None
        for name in PAD_NAMES:
            if np.linalg.norm(pos[:2] - self.pad_pos[name][:2]) < ON_PAD_RADIUS:
                return name
        return None

    def sample_block_offset(self, rng: np.random.Generator) -> tuple[np.ndarray, float]:
        """A block's offset on its pad (2,) and yaw, drawn from ``rng`` as a reset draws
        them (the expert draws its placement targets here)."""
        return sample_block_offset(rng)

    def _misplaced(self, block: str) -> bool:
        """Whether a block resting on a pad stands outside what the task accepts (v0: never)."""
        return False

    def _tipped(self, block: str) -> bool:
        zaxis = self.data.xmat[self._bid(block)].reshape(3, 3)[:, 2]
        return abs(zaxis[2]) < 0.9

    def _next_target(self, block: str) -> str:
        """The pad the canonical swap sends ``block`` to next, given the stage."""
        other = BLOCKS[1 - BLOCKS.index(block)]
        return "pad_buffer" if self.stage == 0 else self.start_pads[other]

    def _after_step(self) -> None:
        self._events = []
        for b in BLOCKS:
            left, right = self.touching_pads(self._block_gids[b])
            held = left and right
            if held and not self._held[b]:
                self._events.append(f"grasp:{b}")
                if self.stage == 3:
                    self._repeat = True
            if self._held[b] and not held:
                self._events.append(f"release:{b}")
            self._held[b] = held
            pad = None if held else self._pad_under(b)
            if pad is not None and pad != self._on[b]:
                self._events.append(f"place:{b}:{pad}")
                if pad != self._next_target(b):
                    self._target_error = True
                self._advance_stage(b, pad)
            if pad is not None or held:
                self._on[b] = pad if not held else None

    def _advance_stage(self, block: str, pad: str) -> None:
        other = BLOCKS[1 - BLOCKS.index(block)]
        before = self.stage
        if self.stage == 0 and pad == "pad_buffer":
            self.stage, self._first_block = 1, block
        elif self.stage == 1 and block != self._first_block and pad == self.start_pads[self._first_block]:
            self.stage = 2
        elif self.stage == 2 and block == self._first_block and pad == self.start_pads[other]:
            self.stage = 3
        if self.stage != before:
            self._events.append(f"subgoal:{self.stage}")

    def swapped(self) -> bool:
        return all(self._pad_under(b) == self.start_pads[BLOCKS[1 - i]] and not self._held[b]
                   for i, b in enumerate(BLOCKS))

    def _task_info(self) -> dict[str, Any]:
        swapped = self.swapped()
        success = (swapped and self.arm_at_home() and not any(self._tipped(b) for b in BLOCKS)
                   and not any(self._misplaced(b) for b in BLOCKS))
        if success:
            tag = None
        elif any(self._tipped(b) or (self._pad_under(b) is None and not self._held[b]) or self._misplaced(b)
                 for b in BLOCKS):
            tag = "Exec"
        elif self._repeat or (self.stage == 3 and not swapped):
            tag = "Repeat"
        elif self._target_error:
            tag = "Target"
        else:
            tag = "Stage"
        return {
            "success": bool(success),
            "stage": int(self.stage),
            "events": list(self._events),
            "object_poses": {b: self.body_pose(b) for b in BLOCKS},
            "start_pads": dict(self.start_pads),
            "swapped": bool(swapped),
            "failure_tag": tag,
        }

    def _numeric_task_info(self, info: dict[str, Any]) -> dict[str, Any]:
        info["object_poses"] = np.stack([info["object_poses"][b] for b in BLOCKS])
        info["start_pads"] = np.array([PAD_NAMES.index(info["start_pads"][b]) for b in BLOCKS])
        return info

    def _object_rows(self) -> np.ndarray:
        rows = np.zeros((2, 8))
        for i, b in enumerate(BLOCKS):
            rows[i, :7] = self.body_pose(b)
            rows[i, 7] = 1.0  # both blocks are always in view
        return rows

    def _fixture_rows(self) -> np.ndarray:
        return np.array([[*self.pad_pos[n], 0.0] for n in PAD_NAMES])


class ObjectSwapV1Env(ObjectSwapEnv):
    """**Task Description:** as ``TFP/ObjectSwap-v0``: a red and a blue block stand on two
    identical pads (A, B); a third, empty buffer pad stands between them. Instruction:
    "swap the red block and the blue block". The robot must move one block to the buffer,
    the other onto the freed pad, the first onto the other freed pad, return home with the
    gripper open, and then keep still until the episode ends (450 steps = 22.5 s). Action
    interface by default ``control_mode="ee_delta"`` (TCP target deltas + gripper, see
    ``A1TaskEnv``); ``control_mode="joint_pos"`` gives v0's joint targets.

    **Randomizations:** which block starts on which pad (fair coin); pad positions
    (+-1 cm each axis); each block's offset from its pad centre, per axis uniform(+-1.0 cm)
    + uniform(+-0.2 cm) (within 1.2 cm), and its yaw uniform(+-0.30 rad) + uniform(+-0.05
    rad) (within 0.35 rad) (``BlockPlacement``); the arm's start pose (home joints
    +- 0.02 rad, in ``ee_delta`` mode straightened to point the gripper down).

    **Success Conditions** (at the final step): each block rests on the pad where the
    other started *inside the start support*: its centre within 1.2 cm of the pad centre
    on each axis and its yaw, folded by the cube's quarter-turn symmetry, within 0.35 rad;
    no block held or tipped; the gripper open; the arm at home (every joint within 0.1
    rad) and at rest. Only the final state counts: swapping back fails, and so does a
    block moved after the swap that does not end inside the support of its swapped pad.

    **Memory Requirement:** the swapped end state is a valid start state: the start
    assignment is random, the expert draws its placements from the distribution a reset
    draws block offsets and yaws from and lands within about 0.5 mm and 0.006 rad of them
    (so its end states lie inside the start support, spread like starts), and the arm
    returns to a pose drawn like the start pose. From the first query to the last the
    agent must remember whether the swap has been done; mid-task, which pad each block
    came from. An agent can try to keep that memory in the scene instead of in itself,
    e.g. leave a block off-centre or turned as a note that the swap is done. The success
    condition admits only end states inside the start support, so a note outside it fails
    the episode; inside it, a note is a pose that starts also take (they are drawn over
    the whole support), so it cannot be told from a start for sure, though a policy could
    still aim at a region starts rarely reach, which no success condition on one final
    state can rule out. The expert's first block follows from the scene (the block on
    pad A goes to the buffer first), so demonstrations hold no arbitrary choice for a
    policy to average over.

    **Leaks through the robot** (kept for its leaderboard entries; ``TFP/ObjectSwap-v2``
    closes it): in ``ee_delta`` mode ``tcp_command - tcp_pose`` is joint friction's static
    tracking error, 0 at every start and about -0.4 mm after any motion (a reader of that
    difference tells starts from ends in 100% of held-out episodes, ``analysis/tells.py``),
    and "at home" accepts joints up to 0.1 rad from home, which no start reaches.

    ``info``: as v0, plus ``in_support`` (per block: it rests on pad A or B inside the
    start support); ``failure_tag`` Exec also covers a block resting on pad A or B outside
    the start support. With ``info="numeric"``: ``in_support`` is (2,) bool in ``BLOCKS``
    order.
    """

    default_control_mode = "ee_delta"
    observe_tcp = True
    placement: BlockPlacement = BlockPlacement()

    def sample_block_offset(self, rng: np.random.Generator) -> tuple[np.ndarray, float]:
        return self.placement.sample(rng)

    def block_offset(self, block: str, pad: str) -> tuple[np.ndarray, float]:
        """A block's offset (2,) from a pad's centre and its yaw (rad, unfolded)."""
        pose = self.body_pose(block)
        return pose[:2] - self.pad_pos[pad][:2], yaw_of_quat(pose[3:])

    def in_support(self, block: str) -> bool:
        """Whether ``block`` rests (not held) on pad A or B inside the start support."""
        pad = None if self._held[block] else self._pad_under(block)
        if pad not in ("pad_a", "pad_b"):
            return False
        return self.placement.contains(*self.block_offset(block, pad))

    def _misplaced(self, block: str) -> bool:
        pad = None if self._held[block] else self._pad_under(block)
        return pad in ("pad_a", "pad_b") and not self.placement.contains(*self.block_offset(block, pad))

    def _task_info(self) -> dict[str, Any]:
        info = super()._task_info()
        info["in_support"] = {b: self.in_support(b) for b in BLOCKS}
        return info

    def _numeric_task_info(self, info: dict[str, Any]) -> dict[str, Any]:
        info = super()._numeric_task_info(info)
        info["in_support"] = np.array([info["in_support"][b] for b in BLOCKS], dtype=bool)
        return info


class ObjectSwapV2Env(StartSupportHome, ObjectSwapV1Env):
    """**Task Description:** ``TFP/ObjectSwap-v1``'s task and scene ("swap the red block and
    the blue block": one block to the buffer, the other onto the freed pad, the first onto
    the other freed pad, then home, and keep still until the episode ends, 450 steps =
    22.5 s), with nothing left in the robot's state that tells "not started" from "done".

    **Randomizations:** v1's, and the start's gripper command (below).

    **Success Conditions:** v1's, with "at home" and "gripper open" the start support
    (below).

    **Memory Requirement:** v1's (whether the swap is done, from the first query to the
    last), with no tell left in the robot's state. What changes from v1 (v1 stays
    registered for its leaderboard entries, and leaks):

    - ``tcp_command`` is not observed. In v1 the commanded TCP target minus the measured
      pose is joint friction's static tracking error: 0 at every start (a reset places the
      arm at equilibrium) and about -0.4 mm after any motion, so one difference of two
      features told starts from ends in 100% of held-out episodes (``analysis/tells.py``).
      ``tcp_pose`` stays (ManiSkill's agents observe it); the delta actions move the
      unobserved target as before.
    - The start's gripper command is drawn uniform in [0, 0.2] (0 fully open, as v1's
      success bound "80% open" already allowed), and the expert ends at a command drawn the
      same way, so a gripper left slightly closed is a pose starts take too.
    - "At home" is the start support itself, judged on the commands in force (which the
      policy sets exactly; the measured pose sags from them by friction and gravity): in
      ``ee_delta`` mode the TCP target within the reset's home box (+-5 mm per axis, yaw
      +-0.02 rad) and the measured TCP within 3 mm of it; in ``joint_pos`` mode every
      joint command within the reset's +-0.02 rad of home and the joints within 0.02 rad of
      their commands; the gripper command within [0, 0.2] and the fingers within 1 mm of
      it; the arm at rest. v1 accepted any joint within 0.1 rad of home, a ring starts never
      reach (a policy could park the arm 2.5 cm out as a note that it had finished).

    Held-out start against end states (100 expert episodes) are at chance for every reader
    of ``analysis/tells.py`` (best 0.52). ``info``: v1's.
    """

