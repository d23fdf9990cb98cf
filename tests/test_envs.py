"""Gymnasium contract, determinism and observation content of the A1 tasks."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import tfp_bench
from tfp_bench.envs import A1_ENV_IDS, ENV_IDS, task_spec
from tfp_bench.envs.a1.base import OBS_MODES
from tfp_bench.envs.a1.ee_control import CONTROL_MODES

STATE_KEYS = {"proprio", "objects", "fixtures", "instruction"}
RGB_KEYS = {"proprio", "front_rgb", "wrist_rgb", "instruction"}


def test_register_envs_accepts_the_package():
    gym.register_envs(tfp_bench)
    assert set(ENV_IDS) <= set(gym.registry)


@pytest.mark.parametrize("control_mode", CONTROL_MODES)
@pytest.mark.parametrize("obs_mode", OBS_MODES)
@pytest.mark.parametrize("env_id", A1_ENV_IDS)
def test_check_env(env_id, obs_mode, control_mode):
    env = gym.make(env_id, obs_mode=obs_mode, image_size=(64, 64), control_mode=control_mode)
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


@pytest.mark.parametrize("env_id", A1_ENV_IDS)
def test_default_control_mode_is_the_rows_action_kind(env_id):
    """Rows whose kind is joint_position (the v0 swap and counting tasks, kept for their
    committed entries) act in joint_pos, delta rows (v1, OccludedIntercept) in ee_delta; the
    env says which kind its actions are, in every mode."""
    env = gym.make(env_id)
    u = env.unwrapped
    assert u.control_mode == ("joint_pos" if task_spec(env_id).action_kind == "joint_position" else "ee_delta")
    assert u.action_kind == task_spec(env_id).action_kind
    assert env.action_space.shape == ((7,) if u.control_mode == "joint_pos" else (5,))
    env.close()
    for mode, kind in (("joint_pos", "joint_position"), ("ee_delta", "delta")):
        env = gym.make(env_id, control_mode=mode)
        assert env.unwrapped.action_kind == kind
        env.close()


@pytest.mark.parametrize("obs_mode", OBS_MODES)
@pytest.mark.parametrize("env_id", A1_ENV_IDS)
def test_observation_keys_and_shapes(env_id, obs_mode):
    env = gym.make(env_id, obs_mode=obs_mode, image_size=(48, 64))
    obs, info = env.reset(seed=3)
    expected = {"state": STATE_KEYS, "rgb": RGB_KEYS, "state+rgb": STATE_KEYS | RGB_KEYS}[obs_mode]
    if env.unwrapped.observe_tcp:  # v1 and v2: the TCP pose; v1 in ee_delta mode also its target
        commanded = env.unwrapped.control_mode == "ee_delta" and env.unwrapped.observe_command
        expected = expected | {"tcp_pose"} | ({"tcp_command"} if commanded else set())
    assert set(obs) == expected
    assert obs in env.observation_space
    if "front_rgb" in obs:
        assert obs["front_rgb"].shape == (48, 64, 3) and obs["front_rgb"].dtype == np.uint8
        assert obs["front_rgb"].std() > 5  # a real picture, not a blank frame
    assert isinstance(obs["instruction"], str) and obs["instruction"]
    for key in ("stage", "events", "success", "failure_tag", "object_poses"):
        assert key in info and key not in obs
    env.close()


@pytest.mark.parametrize("control_mode", CONTROL_MODES)
@pytest.mark.parametrize("obs_mode", ["state", "rgb"])
@pytest.mark.parametrize("env_id", A1_ENV_IDS)
def test_same_seed_gives_bit_identical_episodes(env_id, obs_mode, control_mode):
    def episode():
        env = gym.make(env_id, obs_mode=obs_mode, image_size=(32, 32), control_mode=control_mode)
        obs, _ = env.reset(seed=11)
        env.action_space.seed(5)
        out = [obs]
        for _ in range(15):
            obs, *_ = env.step(env.action_space.sample())
            out.append(obs)
        env.close()
        return out

    a, b = episode(), episode()
    for oa, ob in zip(a, b):
        for k in oa:
            if k == "instruction":
                assert oa[k] == ob[k]
            else:
                np.testing.assert_array_equal(oa[k], ob[k])


@pytest.mark.parametrize("control_mode", CONTROL_MODES)
def test_a_float64_action_steps_like_its_float32_rounding(control_mode):
    """Whoever sends the action, a NumPy script (float64) or a torch policy (float32), the
    episode is the same: the env rounds to its action space's float32."""
    def episode(dtype):
        env = gym.make("TFP/ObjectSwap-v1", control_mode=control_mode)
        obs, _ = env.reset(seed=11)
        rng, low, high = np.random.default_rng(5), env.action_space.low, env.action_space.high
        for _ in range(40):
            obs, *_ = env.step(rng.uniform(low, high).astype(dtype))
        env.close()
        return np.concatenate([obs["proprio"], obs["objects"].ravel()])

    np.testing.assert_array_equal(episode(np.float64), episode(np.float32))


@pytest.mark.parametrize("env_id", A1_ENV_IDS)
def test_different_seeds_give_different_layouts(env_id):
    env = gym.make(env_id)
    a, _ = env.reset(seed=1)
    b, _ = env.reset(seed=2)
    assert not np.array_equal(a["objects"], b["objects"])
    env.close()


def test_object_swap_start_assignment_is_random():
    env = gym.make("TFP/ObjectSwap-v0")
    starts = {env.reset(seed=s)[1]["start_pads"]["red_block"] for s in range(20)}
    assert starts == {"pad_a", "pad_b"}
    env.close()


def test_counting_instruction_states_n_and_supply_exceeds_it():
    env = gym.make("TFP/CountingPickPlace-v0")
    seen = set()
    words = {1: "one", 2: "two", 3: "three"}
    for s in range(30):
        obs, info = env.reset(seed=s)
        n, m = info["n_target"], info["n_supply"]
        seen.add(n)
        assert m > n and m <= 6
        assert obs["instruction"] == f"put {words[n]} block{'s' if n > 1 else ''} into the bin"
        assert int(obs["objects"][:, 7].sum()) == m  # all supply blocks visible at start
    assert seen == {1, 2, 3}
    env.close()


@pytest.mark.parametrize("obs_mode", ["state", "state+rgb"])
def test_bin_contents_are_not_observable(obs_mode):
    """Two episodes that differ only in how many blocks lie in the bin look identical."""
    env = gym.make("TFP/CountingPickPlace-v0", obs_mode=obs_mode, image_size=(64, 64))
    for k in (1, 2):
        empty, info_empty = env.reset(seed=4, options={"n_target": 1, "n_supply": 3, "blocks_in_bin": 0})
        full, info_full = env.reset(seed=4, options={"n_target": 1, "n_supply": 3, "blocks_in_bin": k})
        assert info_empty["in_bin"] == 0 and info_full["in_bin"] == k
        for key in empty:
            if key == "instruction":
                assert empty[key] == full[key]
            elif key.endswith("_rgb"):
                np.testing.assert_array_equal(empty[key], full[key], err_msg=f"{key} reveals the bin")
            else:
                # MuJoCo's global solver couples contact islands at round-off level
                # (~1e-16); anything a policy could read would be many orders larger.
                np.testing.assert_allclose(empty[key], full[key], rtol=0, atol=1e-9,
                                           err_msg=f"{key} reveals the bin")
    env.close()


def test_counting_blocks_in_bin_are_masked_after_a_drop():
    env = gym.make("TFP/CountingPickPlace-v0").unwrapped
    env.reset(seed=0, options={"n_target": 1, "n_supply": 2})
    block = env.supply_blocks()[0]
    env.set_free_body_pose(block, env.drop_point + np.array([0, 0, 0.03]))
    for _ in range(20):
        obs, _, _, _, info = env.step(np.concatenate([env.home_qpos, [0.0]]))
    assert info["in_bin"] == 1
    assert obs["objects"][:, 7].sum() == 1 and np.all(obs["objects"][1:] == 0)
    env.close()


@pytest.mark.parametrize("n_supply", [3, 6])
def test_counting_taking_the_next_block_leaves_a_fresh_smaller_row(n_supply):
    """The expert's block is the row's far end, and taking it leaves a layout that a fresh
    episode with one block fewer also has: the supply does not show how many were taken."""
    from tfp_bench.envs.counting_pick_place import ROW_JITTER, ROW_PITCH, ROW_START

    env = gym.make("TFP/CountingPickPlace-v0").unwrapped
    obs, _ = env.reset(seed=3, options={"n_target": 2, "n_supply": n_supply})
    xs = np.sort(obs["objects"][: n_supply, 0])
    np.testing.assert_allclose(xs, ROW_START[0] + ROW_PITCH * np.arange(n_supply), atol=ROW_JITTER[0] + 1e-3)
    block = env.next_block()
    assert env.data.xpos[env._bid(block)][0] == max(env.data.xpos[env._bid(b)][0] for b in env.supply_blocks())
    env.set_free_body_pose(block, env.drop_point + np.array([0, 0, 0.03]))
    for _ in range(20):
        after, _, _, _, info = env.step(np.concatenate([env.home_qpos, [0.0]]))
    assert info["in_bin"] == 1 and env.next_block() != block
    fresh, _ = env.reset(seed=3, options={"n_target": 1, "n_supply": n_supply - 1})
    k = n_supply - 1
    assert after["objects"][:, 7].sum() == fresh["objects"][:, 7].sum() == k
    np.testing.assert_allclose(after["objects"][:k, :2], fresh["objects"][:k, :2],
                               atol=2 * max(ROW_JITTER) + 1e-3)
    env.close()


def test_render_returns_front_camera():
    env = gym.make("TFP/ObjectSwap-v0", render_mode="rgb_array", image_size=(40, 56))
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (40, 56, 3) and frame.dtype == np.uint8
    env.close()
