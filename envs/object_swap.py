"""TFP/ObjectSwap-v0: swap two blocks using a buffer pad, then stop."""

from __future__ import annotations

from typing import Any

import numpy as np

from .a1.base import A1TaskEnv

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

    **Memory Requirement:** the swapped end state is itself a valid start state (the
    start assignment is random, and start and end poses of blocks and arm share one
    distribution), so from the first query to the last the agent must remember whether
    the swap has been done; mid-task, which pad each block came from.

    ``info`` (privileged, for analysis only): ``stage`` (0 start, 1 first block on the
    buffer, 2 second block moved, 3 swapped), ``events`` (``grasp:<block>``,
    ``release:<block>``, ``place:<block>:<pad>``, ``subgoal:<stage>``), ``object_poses``,
    ``start_pads``, ``swapped``, ``success``, ``failure_tag`` (the tag if the episode
    ended now: Exec - a block off every pad and not held, or tipped; Repeat - a block
    moved after the swap was complete; Target - a block placed on a pad that is not the
    next one in the swap; Stage - the swap is incomplete or the arm is not back home).
    """

    n_objects = 2
    n_fixtures = 3
    valid_options = ("red_on",)  # "pad_a" or "pad_b": force the start assignment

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
    def _init_episode(self, rng: np.random.Generator, options: dict[str, Any]) -> str:
        self.pad_pos: dict[str, np.ndarray] = {}
        for name in PAD_NAMES:
            xy = np.array(PAD_NOMINAL[name]) + rng.uniform(-PAD_JITTER, PAD_JITTER, size=2)
            self.pad_pos[name] = np.array([xy[0], xy[1], 0.0])
            self.data.mocap_pos[self.model.body_mocapid[self._bid(name)]] = (xy[0], xy[1], 0.0005)
        red_first = bool(rng.integers(2))
        if "red_on" in options:
            if options["red_on"] not in ("pad_a", "pad_b"):
                raise ValueError(f"option red_on must be 'pad_a' or 'pad_b', got {options['red_on']!r}")
            red_first = options["red_on"] == "pad_a"
        self.start_pads = {"red_block": "pad_a" if red_first else "pad_b",
                           "blue_block": "pad_b" if red_first else "pad_a"}
        for block, pad in self.start_pads.items():
            off, yaw = sample_block_offset(rng)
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

    def _pad_under(self, block: str) -> str | None:
        pos = self.data.xpos[self._bid(block)]
        if pos[2] > BLOCK_HALF + 0.006:
            return None
        for name in PAD_NAMES:
            if np.linalg.norm(pos[:2] - self.pad_pos[name][:2]) < ON_PAD_RADIUS:
                return name
        return None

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
        success = swapped and self.arm_at_home() and not any(self._tipped(b) for b in BLOCKS)
        if success:
            tag = None
        elif any(self._tipped(b) or (self._pad_under(b) is None and not self._held[b]) for b in BLOCKS):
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

    def _object_rows(self) -> np.ndarray:
        rows = np.zeros((2, 8))
        for i, b in enumerate(BLOCKS):
            rows[i, :7] = self.body_pose(b)
            rows[i, 7] = 1.0  # both blocks are always in view
        return rows

    def _fixture_rows(self) -> np.ndarray:
        return np.array([[*self.pad_pos[n], 0.0] for n in PAD_NAMES])
