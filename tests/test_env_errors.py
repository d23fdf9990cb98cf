"""Bad input gets a clear error; physics failures truncate instead of emitting NaN."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import tfp_bench  # noqa: F401
from tfp_bench.envs import A1_ENV_IDS, check_env_id, make_expert
from tfp_bench.envs.a1.base import A1EnvConfig


@pytest.fixture
def env():
    e = gym.make("TFP/ObjectSwap-v0")
    e.reset(seed=0)
    yield e
    e.close()


def test_wrong_shape(env):
    with pytest.raises(ValueError, match=r"shape \(7,\).*got shape \(6,\)"):
        env.step(np.zeros(6))


def test_wrong_dtype(env):
    with pytest.raises(ValueError, match=r"real-valued.*got dtype"):
        env.step(np.array(["a"] * 7))
    with pytest.raises(ValueError, match=r"real-valued.*got dtype complex"):
        env.step(np.zeros(7, dtype=complex))


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite(env, bad):
    a = np.concatenate([env.unwrapped.home_qpos, [0.0]])
    a[2] = bad
    with pytest.raises(ValueError, match=r"NaN or inf at indices \[2\].*Box"):
        env.step(a)


def test_out_of_range_is_clipped(env):
    u = env.unwrapped
    a = np.concatenate([u.home_qpos, [5.0]])
    a[1] = 100.0
    env.step(a)
    assert u.data.ctrl[1] == pytest.approx(u.action_space.high[1])
    assert u.data.ctrl[6] == pytest.approx(0.0)  # gripper command 1 (closed) after clipping


def test_unknown_obs_mode():
    with pytest.raises(ValueError, match=r"unknown obs_mode 'depth'; valid obs modes: state, rgb, state\+rgb"):
        gym.make("TFP/ObjectSwap-v0", obs_mode="depth")


@pytest.mark.parametrize("env_id", A1_ENV_IDS)
def test_unknown_reset_option(env_id):
    env = gym.make(env_id)
    with pytest.raises(ValueError, match=r"unknown reset option\(s\) \['colour'\].*valid options:"):
        env.reset(seed=0, options={"colour": "red"})
    env.close()


def test_invalid_option_values():
    env = gym.make("TFP/CountingPickPlace-v0")
    with pytest.raises(ValueError, match=r"n_target must be one of \(1, 2, 3\), got 4"):
        env.reset(seed=0, options={"n_target": 4})
    with pytest.raises(ValueError, match=r"n_supply must be in \(2, 6\]"):
        env.reset(seed=0, options={"n_target": 2, "n_supply": 2})
    with pytest.raises(ValueError, match=r"blocks_in_bin must be in \[0, 1\]"):
        env.reset(seed=0, options={"n_target": 2, "n_supply": 5, "blocks_in_bin": 2})
    env.close()
    env = gym.make("TFP/ObjectSwap-v0")
    with pytest.raises(ValueError, match=r"red_on must be 'pad_a' or 'pad_b'"):
        env.reset(seed=0, options={"red_on": "pad_c"})
    env.close()


def test_timestep_divisibility_is_checked():
    with pytest.raises(ValueError, match=r"whole multiple of physics_dt"):
        A1EnvConfig(control_dt=0.05, physics_dt=0.003)
    with pytest.raises(ValueError, match=r"whole multiple"):
        gym.make("TFP/ObjectSwap-v0", physics_dt=0.0035)
    assert A1EnvConfig(control_dt=0.05, physics_dt=0.005).n_substeps == 10


def test_bad_image_size():
    with pytest.raises(ValueError, match=r"image_size must be \(height, width\)"):
        gym.make("TFP/ObjectSwap-v0", image_size=(8, 8))


def test_unknown_env_id_lists_valid_ones():
    with pytest.raises(ValueError, match=r"unknown env id 'TFP/Nope-v0'; valid ids: TFP/ObjectSwap-v0"):
        check_env_id("TFP/Nope-v0")
    with pytest.raises(TypeError, match=r"np.random.Generator"):
        make_expert("TFP/ObjectSwap-v0", 3)


def test_physics_blow_up_truncates_with_flag(env):
    u = env.unwrapped
    before = env.step(np.concatenate([u.home_qpos, [0.0]]))[0]
    u.data.qvel[:] = 1e9
    obs, reward, terminated, truncated, info = env.step(np.concatenate([u.home_qpos, [0.0]]))
    assert truncated and not terminated and info["physics_unstable"]
    for k in ("proprio", "objects", "fixtures"):
        assert np.isfinite(obs[k]).all()
    np.testing.assert_allclose(obs["objects"], before["objects"], atol=1e-6)  # last good state
