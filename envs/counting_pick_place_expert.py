"""Scripted expert for TFP/CountingPickPlace-v0 (privileged state + IK)."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from .a1.expert import A1Expert, wrap_quarter_turn, yaw_of_quat
from .counting_pick_place import CountingPickPlaceEnv


class CountingPickPlaceExpert(A1Expert):
    """Drops N supply blocks through the bin opening one by one, each time the one at the
    row's far end (``env.next_block``), then returns home and holds still."""

    drop_height = 0.10   # TCP above the lid opening when releasing
    drop_jitter = 0.008  # m, uniform, each axis, on the release point

    def plan(self, env: CountingPickPlaceEnv) -> Iterator[list[np.ndarray]]:
        yield self.pause(self.config.max_start_wait)
        for _ in range(env.n_target):
            block = env.next_block()
            pose = env.body_pose(block)
            grasp_yaw = wrap_quarter_turn(yaw_of_quat(pose[3:]))
            yield from self.pick(pose[:3], grasp_yaw)
            drop = env.drop_point + np.array([*self.rng.uniform(-self.drop_jitter, self.drop_jitter, 2),
                                              self.drop_height])
            yield self.move(drop, 0.0)
            yield self.gripper(0.0)
            yield self.move(drop + np.array([0.0, 0.0, 0.03]), 0.0, speed=0.15) + self.pause()
        yield self.go_home()
