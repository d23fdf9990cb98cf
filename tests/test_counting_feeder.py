"""CountingPickPlace-v2's feeder: a block in the bin is replaced in its slot, with a fresh
draw of the start's jitter, once the slot is clear; the row keeps its start length."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from tfp_bench.envs.counting_pick_place import BIN_HALF, ROW_JITTER, ROW_PITCH

pytestmark = pytest.mark.mujoco


def _drop_in_bin(env, block: str) -> None:
    u = env.unwrapped
    u.set_free_body_pose(block, u.bin_pos + np.array([-BIN_HALF[0] + 0.03, 0.0, 0.06]), 0.0)


def _rows(obs) -> int:
    return int(obs["objects"][:, 7].sum())


def test_a_block_in_the_bin_is_replaced_in_its_slot_and_the_row_keeps_its_length():
    env = gym.make("TFP/CountingPickPlace-v2")
    obs, info = env.reset(seed=11, options={"n_target": 2, "n_supply": 3})
    u = env.unwrapped
    assert _rows(obs) == 3 and info["fed"] == 0 and "tcp_command" not in obs
    far = u.next_block()
    slot = u.slot_of[far]
    _drop_in_bin(env, far)
    hold = np.zeros(5)
    hold[4] = u.grip_command * 2 - 1
    obs, _, _, _, info = env.step(hold)
    assert info["stage"] == 1 and info["fed"] == 1
    fed = [e for e in info["events"] if e.startswith("feed:")]
    assert len(fed) == 1 and _rows(obs) == 3
    new = fed[0].split(":")[1]
    offset = u.data.xpos[u._bid(new)][:2] - u.slot_xy(slot)
    assert np.all(np.abs(offset) <= np.array(ROW_JITTER) + 1e-3), offset
    assert u.next_block() == new and u.slot_of[new] == slot
    # the feeder's draws are the reset's: the same seed feeds the same block the same way
    again = gym.make("TFP/CountingPickPlace-v2")
    again.reset(seed=11, options={"n_target": 2, "n_supply": 3})
    _drop_in_bin(again, again.unwrapped.next_block())
    again.step(hold)
    np.testing.assert_array_equal(again.unwrapped.data.qpos, u.data.qpos)
    env.close(), again.close()


def test_the_feeder_waits_while_the_gripper_is_over_the_slot():
    env = gym.make("TFP/CountingPickPlace-v2")
    env.reset(seed=12, options={"n_target": 1, "n_supply": 2})
    u = env.unwrapped
    far = u.next_block()
    slot = u.slot_of[far]
    _drop_in_bin(env, far)
    tcp = u.tcp_pose()[:2]
    u.row_anchor = u.row_anchor + (tcp - u.slot_xy(slot))   # the slot right under the gripper
    hold = np.zeros(5)
    hold[4] = u.grip_command * 2 - 1
    _, _, _, _, info = env.step(hold)
    assert info["fed"] == 0 and u._empty_slots == [slot]
    u.row_anchor = u.row_anchor + np.array([ROW_PITCH * 4, 0.0])   # now far from it
    _, _, _, _, info = env.step(hold)
    assert info["fed"] == 1 and not u._empty_slots
    env.close()


@pytest.mark.parametrize("options,message", [({"n_supply": 6}, "n_supply"), ({"n_target": 4}, "n_target"),
                                             ({"blocks_in_bin": 4}, "blocks_in_bin"),
                                             ({"n_supply": 2.0}, "n_supply")])
def test_bad_options_are_refused_with_what_was_expected(options, message):
    env = gym.make("TFP/CountingPickPlace-v2")
    with pytest.raises(ValueError, match=message):
        env.reset(seed=0, options=options)
    env.close()
