"""Scripted expert for TFP/ObjectSwap-v0 (privileged state + IK)."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from .a1.expert import A1Expert, wrap_quarter_turn, yaw_of_quat
from .object_swap import BLOCK_HALF, BLOCKS, ObjectSwapEnv, sample_block_offset


class ObjectSwapExpert(A1Expert):
    """Moves a randomly chosen block to the buffer, the other onto the freed pad, the
    first onto the other freed pad, then returns home and holds still."""

    def plan(self, env: ObjectSwapEnv) -> Iterator[list[np.ndarray]]:
        yield self.pause(self.config.max_start_wait)
        first = BLOCKS[int(self.rng.integers(2))]
        second = BLOCKS[1 - BLOCKS.index(first)]
        moves = [(first, "pad_buffer"), (second, env.start_pads[first]), (first, env.start_pads[second])]
        for block, pad in moves:
            pose = env.body_pose(block)  # read when this move is planned
            grasp_yaw = wrap_quarter_turn(yaw_of_quat(pose[3:]))
            yield from self.pick(pose[:3], grasp_yaw)
            off, yaw = sample_block_offset(self.rng)
            target = env.pad_pos[pad] + np.array([off[0], off[1], BLOCK_HALF])
            # rotate the held block from its current yaw to the drawn one
            place_yaw = grasp_yaw + wrap_quarter_turn(yaw - yaw_of_quat(pose[3:]))
            yield from self.place(target, place_yaw)
        yield self.go_home()
