"""The ``ee_delta`` action interface of the A1 tasks (envs/a1/ee_control.py) and what
``TFP/ObjectSwap-v1`` and ``TFP/CountingPickPlace-v1`` change."""

from __future__ import annotations

import inspect

import gymnasium as gym
import numpy as np
import pytest

import tfp_bench  # noqa: F401
from tfp_bench.envs import expert_rng, make_expert
from tfp_bench.envs.a1.arm import FINGER_TRAVEL
from tfp_bench.envs.a1.ee_control import EEControlConfig, gripper_command
from tfp_bench.envs.object_swap import BLOCK_HALF, BlockPlacement, ObjectSwapEnv

pytestmark = pytest.mark.mujoco


def _ee(env_id: str = "TFP/ObjectSwap-v1", seed: int = 0, **kw) -> gym.Env:
    env = gym.make(env_id, control_mode="ee_delta", max_episode_steps=10**6, **kw)
    env.reset(seed=seed)
    return env


def _hold(grip: float = -1.0) -> np.ndarray:
    return np.array([0.0, 0.0, 0.0, 0.0, grip])


@pytest.mark.parametrize("kwargs, match", [
    ({"pos_step": 0}, r"EEControlConfig.pos_step must be a finite number > 0, got 0"),
    ({"yaw_step": float("nan")}, r"EEControlConfig.yaw_step must be a finite number > 0, got nan"),
    ({"yaw_limit": 4.0}, r"EEControlConfig.yaw_limit must be in \(0, pi\), got 4.0"),
    ({"ik_iters": 0}, r"EEControlConfig.ik_iters must be an integer >= 1, got 0"),
    ({"workspace_low": (0.6, -0.3, 0.0)}, r"EEControlConfig.workspace_low/high must be finite \(3,\) corners with "
                                          r"low < high, got \(0.6, -0.3, 0.0\), \(0.55, 0.3, 0.3\)"),
    ({"home_tilt_noise": -0.1}, r"EEControlConfig.home_tilt_noise must be a finite number >= 0, got -0.1"),
])
def test_ee_config_is_validated(kwargs, match):
    with pytest.raises(ValueError, match=match):
        EEControlConfig(**kwargs)


@pytest.mark.parametrize("kwargs, match", [
    ({"offset": -0.01}, r"BlockPlacement.offset must be a finite number >= 0, got -0.01"),
    ({"yaw": 0.0}, r"BlockPlacement.offset and .yaw must be > 0"),
    ({"yaw": 0.6, "yaw_blur": 0.3}, r"yaw \+ yaw_blur must be < pi/4"),
])
def test_block_placement_is_validated(kwargs, match):
    with pytest.raises(ValueError, match=match):
        BlockPlacement(**kwargs)


def test_block_placement_samples_fill_exactly_their_support():
    p = BlockPlacement()
    rng = np.random.default_rng(0)
    draws = [p.sample(rng) for _ in range(4000)]
    off = np.stack([d[0] for d in draws])
    yaw = np.array([d[1] for d in draws])
    assert p.offset_support == pytest.approx(0.012) and p.yaw_support == pytest.approx(0.35)
    assert np.abs(off).max() <= p.offset_support and np.abs(yaw).max() <= p.yaw_support
    assert np.abs(off).max() > 0.97 * p.offset_support  # the edges are reached, rarely
    assert all(p.contains(o, y) for o, y in draws[:200])
    assert not p.contains(np.array([0.0125, 0.0]), 0.0) and not p.contains(np.zeros(2), 0.36)
    assert p.contains(np.zeros(2), 0.2 + np.pi / 2)  # a quarter turn is the same cube


def test_gripper_command_maps_minus_one_to_open():
    assert [gripper_command(a) for a in (-1.0, 0.0, 1.0)] == [0.0, 0.5, 1.0]
    env = _ee()
    u = env.unwrapped
    for a, finger in ((-1.0, FINGER_TRAVEL), (1.0, 0.0), (0.0, FINGER_TRAVEL / 2)):
        env.step(_hold(a))
        assert u.data.ctrl[6] == pytest.approx(finger) and u.data.ctrl[7] == pytest.approx(finger)
    env.close()


def test_action_scales_move_the_target_exactly():
    env = _ee()
    c = env.unwrapped.ee_controller
    pos0, yaw0 = c.target
    env.step(np.array([1.0, -0.5, 0.25, 0.0, -1.0]))
    pos1, yaw1 = c.target
    np.testing.assert_allclose(pos1 - pos0, [0.02, -0.01, 0.005], atol=1e-15)
    env.step(np.array([0.0, 0.0, 0.0, -1.0, -1.0]))
    assert c.target[1] - yaw1 == pytest.approx(-0.1, abs=1e-15) and yaw1 == yaw0
    env.close()


def test_zero_action_holds_the_start_pose():
    """At reset the arm sits at the IK solution of its target, gravity compensated; a zero
    action leaves it there (no drift that would tell a start from later)."""
    env = _ee(seed=3)
    u = env.unwrapped
    start = u.arm_qpos
    site = u.model.site("tcp").id
    for _ in range(30):
        obs, _, _, _, info = env.step(_hold())
    assert np.abs(u.arm_qpos - start).max() < 1e-6
    assert np.linalg.norm(u.data.site_xpos[site] - u.ee_controller.target[0]) < 1e-4
    assert info["arm_at_home"]
    env.close()


def test_target_stays_in_the_workspace_and_the_arm_reaches_it():
    env = _ee()
    u = env.unwrapped
    c = u.ee_controller
    site = u.model.site("tcp").id
    for _ in range(30):
        env.step(np.array([0.0, 0.0, 1.0, 0.0, -1.0]))
    assert c.target[0][2] == pytest.approx(c.config.workspace_high[2])
    for _ in range(60):  # far corner: the box's, then pulled onto the reach ball
        env.step(np.array([1.0, 1.0, -1.0, 1.0, -1.0]))
    pos, yaw = c.target
    assert np.all(pos >= c.ws_lo) and np.all(pos <= c.ws_hi) and yaw == pytest.approx(c.config.yaw_limit)
    assert np.linalg.norm(pos - c.reach_c) <= c.config.reach_radius + 1e-12
    for _ in range(30):
        env.step(_hold())
    assert np.linalg.norm(u.data.site_xpos[site] - pos) < 2e-3  # reached (at rest, friction band)
    z_axis = u.data.site_xmat[site].reshape(3, 3)[:, 2]
    assert z_axis[2] < -np.cos(0.03)  # pointing down, up to the episode's small tilt
    env.close()


@pytest.mark.parametrize("env_id", ["TFP/ObjectSwap-v1", "TFP/CountingPickPlace-v1"])
def test_a_seed_gives_the_same_scene_in_both_control_modes(env_id):
    joint = gym.make(env_id, control_mode="joint_pos")
    ee = gym.make(env_id, control_mode="ee_delta")
    for seed in (0, 5, 1_000_003):
        a, info_a = joint.reset(seed=seed)
        b, info_b = ee.reset(seed=seed)
        for key in ("objects", "fixtures"):
            np.testing.assert_array_equal(a[key], b[key])
        assert a["instruction"] == b["instruction"]
        assert not np.array_equal(a["proprio"], b["proprio"])  # home joints vs home TCP pose
        assert info_b["arm_at_home"]
    joint.close()
    ee.close()


@pytest.mark.parametrize("control_mode", ["joint_pos", "ee_delta"])
def test_counting_v1_is_v0_with_another_default(control_mode):
    """Nothing but the default control mode changes from v0 to v1: the same mode replays the
    same episode, bit for bit (so tests/test_experts.py runs the expert on it once)."""
    def run(env_id):
        env = gym.make(env_id, control_mode=control_mode)
        obs, info = env.reset(seed=12)
        env.action_space.seed(4)
        out = [(obs, info["n_target"])]
        for _ in range(12):
            obs, r, _, _, info = env.step(env.action_space.sample())
            out.append((obs, r))
        env.close()
        return out

    for (oa, ra), (ob, rb) in zip(run("TFP/CountingPickPlace-v0"), run("TFP/CountingPickPlace-v1")):
        assert ra == rb
        for key in oa:
            if key == "instruction":
                assert oa[key] == ob[key]
            else:
                np.testing.assert_array_equal(oa[key], ob[key])
    v1 = gym.make("TFP/CountingPickPlace-v1")
    assert v1.unwrapped.control_mode == "ee_delta"
    v1.close()


def _place_swapped(env, red_off, red_yaw, blue_off=(0.003, -0.002), blue_yaw=-0.1):
    """Teleport the blocks onto their swapped pads (red started on pad A) at given offsets."""
    u = env.unwrapped
    for block, pad, off, yaw in (("red_block", "pad_b", red_off, red_yaw), ("blue_block", "pad_a", blue_off, blue_yaw)):
        p = u.pad_pos[pad]
        u.set_free_body_pose(block, np.array([p[0] + off[0], p[1] + off[1], BLOCK_HALF]), yaw)


def _settle(env, steps=15):
    u = env.unwrapped
    act = _hold() if u.control_mode == "ee_delta" else np.concatenate([u.home_qpos, [0.0]])
    for _ in range(steps):
        info = env.step(act)[4]
    return info


def test_object_swap_v1_success_needs_every_block_inside_the_start_support():
    """A note written into the scene (a block left off-centre or turned, still on its pad)
    fails v1, where v0 accepts it."""
    env = gym.make("TFP/ObjectSwap-v1", max_episode_steps=10**6)
    env.reset(seed=1, options={"red_on": "pad_a"})
    _place_swapped(env, (0.008, -0.011), 0.3)
    info = _settle(env)
    assert info["success"] and info["failure_tag"] is None
    assert info["in_support"] == {"red_block": True, "blue_block": True}
    for off, yaw in (((0.015, 0.0), 0.0), ((0.0, -0.02), 0.1), ((0.0, 0.0), 0.45)):
        env.reset(seed=1, options={"red_on": "pad_a"})
        _place_swapped(env, off, yaw)
        info = _settle(env)
        assert info["swapped"] and not info["success"] and info["failure_tag"] == "Exec"
        assert info["in_support"] == {"red_block": False, "blue_block": True}
    env.close()
    v0 = gym.make("TFP/ObjectSwap-v0", max_episode_steps=10**6)
    v0.reset(seed=1, options={"red_on": "pad_a"})
    _place_swapped(v0, (0.015, 0.0), 0.0)
    assert _settle(v0, 30)["success"]  # the leak v1 closes
    v0.close()


def test_object_swap_v1_numeric_info_has_in_support():
    env = gym.make("TFP/ObjectSwap-v1", info="numeric")
    _, info = env.reset(seed=0)
    assert info["in_support"].dtype == bool and info["in_support"].shape == (2,) and info["in_support"].all()
    env.close()


@pytest.mark.parametrize("red_on", ["pad_a", "pad_b"])
def test_object_swap_v1_expert_moves_the_block_on_pad_a_first(red_on):
    env = gym.make("TFP/ObjectSwap-v1")
    _, info = env.reset(seed=9, options={"red_on": red_on})
    on_a = next(b for b, p in info["start_pads"].items() if p == "pad_a")
    expert = make_expert("TFP/ObjectSwap-v1", expert_rng(9))
    expert.reset(env)
    for _ in range(200):
        info = env.step(expert.act(env))[4]
        places = [e for e in info["events"] if e.startswith("place:")]
        if places:
            assert places == [f"place:{on_a}:pad_buffer"]
            break
    else:
        pytest.fail("the expert placed nothing in 200 steps")
    env.close()


def test_v0_docstring_says_it_leaks_and_v1_replaces_it():
    doc = inspect.getdoc(ObjectSwapEnv)
    assert "This version leaks" in doc and "TFP/ObjectSwap-v1" in doc and "replaces it" in doc
