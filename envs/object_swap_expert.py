"""Scripted experts for TFP/ObjectSwap-v0 and -v1 (privileged state + IK)."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from .a1.expert import A1Expert, wrap_quarter_turn, yaw_of_quat
from .object_swap import BLOCK_HALF, BLOCKS, ObjectSwapEnv


class ObjectSwapExpert(A1Expert):
    """Moves a randomly chosen block to the buffer, the other onto the freed pad, the
    first onto the other freed pad, then returns home and holds still. Each placement
    target is drawn like a reset's block offset and yaw (``env.sample_block_offset``)."""

    def first_block(self, env: ObjectSwapEnv) -> str:
        """The block that goes to the buffer first: a coin (v0)."""
        return BLOCKS[int(self.rng.integers(2))]

    def plan(self, env: ObjectSwapEnv) -> Iterator[list[np.ndarray]]:
        yield self.pause(self.config.max_start_wait)
        first = self.first_block(env)
        second = BLOCKS[1 - BLOCKS.index(first)]
        moves = [(first, "pad_buffer"), (second, env.start_pads[first]), (first, env.start_pads[second])]
        for block, pad in moves:
            pose = env.body_pose(block)  # read when this move is planned
            grasp_yaw = wrap_quarter_turn(yaw_of_quat(pose[3:]))
            yield from self.pick(pose[:3], grasp_yaw)
            off, yaw = env.sample_block_offset(self.rng)
            target = env.pad_pos[pad] + np.array([off[0], off[1], BLOCK_HALF])
            # rotate the held block from its current yaw to the drawn one
            place_yaw = grasp_yaw + wrap_quarter_turn(yaw - yaw_of_quat(pose[3:]))
            yield from self.place(target, place_yaw)
        yield self.go_home()


class ObjectSwapV1Expert(ObjectSwapExpert):
    """The v0 expert with the block on pad A always first (a function of the scene, not a
    coin) and, in ``joint_pos`` mode, gravity feedforward on its joint targets, so that
    its placements land inside the start support as they do in ``ee_delta`` mode."""

    gravity_feedforward = True

    def first_block(self, env: ObjectSwapEnv) -> str:
        return next(b for b in BLOCKS if env.start_pads[b] == "pad_a")


class ObjectSwapV2Expert(ObjectSwapV1Expert):
    """The v1 expert, ending like a v2 start (``A1Expert.go_home`` sets the gripper to a
    command drawn as a reset draws it, uniform in [0, ``start_grip_max``])."""
