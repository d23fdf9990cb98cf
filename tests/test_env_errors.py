"""Bad input gets a clear error; physics failures truncate instead of emitting NaN."""

from __future__ import annotations

import re

import gymnasium as gym
import numpy as np
import pytest

import tfp_bench  # noqa: F401
from tfp_bench.envs import A1_ENV_IDS, check_env_id, make_expert, task_spec
from tfp_bench.envs.a1.base import A1EnvConfig

from .conftest import task_params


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


@pytest.fixture
def ee_env():
    e = gym.make("TFP/ObjectSwap-v0", control_mode="ee_delta")
    e.reset(seed=0)
    yield e
    e.close()


def test_ee_wrong_shape_dtype_and_non_finite(ee_env):
    with pytest.raises(ValueError, match=r"shape \(5,\) in Box\(-1.0, 1.0, \(5,\), float32\), got shape \(7,\)"):
        ee_env.step(np.zeros(7))
    with pytest.raises(ValueError, match=r"real-valued.*got dtype"):
        ee_env.step(np.array(["a"] * 5))
    a = np.zeros(5)
    a[3] = np.nan
    with pytest.raises(ValueError, match=r"NaN or inf at indices \[3\].*Box"):
        ee_env.step(a)


def test_ee_out_of_range_is_clipped(ee_env):
    u = ee_env.unwrapped
    before, _ = u.ee_controller.target
    ee_env.step(np.array([5.0, 0.0, 0.0, 0.0, 5.0]))
    after, _ = u.ee_controller.target
    np.testing.assert_allclose(after - before, [u.ee_controller.config.pos_step, 0.0, 0.0], atol=1e-15)
    assert u.data.ctrl[6] == pytest.approx(0.0)  # gripper command +1 (closed) after clipping


@pytest.mark.parametrize("env_id", A1_ENV_IDS)
@pytest.mark.parametrize("mode", ["torque", "ee", "", 3, ["ee_delta"]], ids=repr)
def test_unknown_control_mode(env_id, mode):
    with pytest.raises(ValueError, match=r"unknown control_mode " + re.escape(repr(mode))
                       + r"; valid: 'joint_pos', 'ee_delta'"):
        gym.make(env_id, control_mode=mode)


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


# ------------------------------------------------- bad arguments: a clear ValueError first
NAN, INF = float("nan"), float("inf")
FINITE = r"must be a finite number of seconds in "


def _got(value) -> str:
    return re.escape(f"got {value!r}")


@pytest.mark.parametrize("env_id", A1_ENV_IDS)
@pytest.mark.parametrize("kwargs, match", [
    ({"control_dt": NAN}, r"control_dt " + FINITE + r"\(0, 1\], " + _got(NAN)),
    ({"control_dt": INF}, r"control_dt " + FINITE + r"\(0, 1\], " + _got(INF)),
    ({"control_dt": "0.05"}, r"control_dt " + FINITE + r"\(0, 1\], " + _got("0.05")),
    ({"control_dt": None}, r"control_dt " + FINITE + r"\(0, 1\], " + _got(None)),
    ({"control_dt": True}, r"control_dt " + FINITE + r"\(0, 1\], " + _got(True)),
    ({"control_dt": 1e6}, r"control_dt must be in \(0, 1\] seconds, " + _got(1e6)),  # reset used to hang
    ({"control_dt": -0.05}, r"control_dt must be in \(0, 1\] seconds, " + _got(-0.05)),
    ({"physics_dt": NAN}, r"physics_dt " + FINITE + r"\[0.0001, control_dt\], " + _got(NAN)),
    ({"physics_dt": INF}, r"physics_dt " + FINITE + r"\[0.0001, control_dt\], " + _got(INF)),
    ({"physics_dt": "0.0025"}, r"physics_dt " + FINITE + r"\[0.0001, control_dt\], " + _got("0.0025")),
    ({"physics_dt": None}, r"physics_dt " + FINITE + r"\[0.0001, control_dt\], " + _got(None)),
    ({"physics_dt": 1e-7}, r"physics_dt must be in \[0.0001, control_dt=0.05\] seconds, " + _got(1e-7)),
    ({"physics_dt": 0.1}, r"physics_dt must be in \[0.0001, control_dt=0.05\] seconds, " + _got(0.1)),
    ({"image_size": 128}, r"image_size must be \(height, width\) integers in \[16, 1024\], " + _got(128)),
    ({"image_size": None}, r"image_size must be \(height, width\) integers in \[16, 1024\], " + _got(None)),
    ({"image_size": (128.0, 128.0)}, r"image_size must be \(height, width\) integers in \[16, 1024\], "
     + _got((128.0, 128.0))),
    ({"image_size": (-128, 128)}, r"image_size must be \(height, width\) integers" + ".*" + _got((-128, 128))),
    ({"image_size": (True, 128)}, r"image_size must be \(height, width\) integers" + ".*" + _got((True, 128))),
    ({"image_size": "ab"}, r"image_size must be \(height, width\) integers" + ".*" + _got("ab")),
], ids=lambda v: repr(v)[:40] if isinstance(v, dict) else "")
def test_bad_timing_and_image_size(env_id, kwargs, match):
    with pytest.raises(ValueError, match=match):
        gym.make(env_id, obs_mode="rgb", **kwargs)


def test_valid_numeric_variants_are_kept():
    env = gym.make("TFP/ObjectSwap-v0", obs_mode="rgb", image_size=[np.int64(32), 48],
                   control_dt=np.float64(0.05), physics_dt=0.005)
    cfg = env.unwrapped.config
    assert cfg.image_size == (32, 48) and all(type(s) is int for s in cfg.image_size)
    assert cfg.n_substeps == 10
    assert env.reset(seed=0)[0]["front_rgb"].shape == (32, 48, 3)
    env.close()


_ENVS: dict[str, gym.Env] = {}


def _env(env_id: str) -> gym.Env:
    """One env per id for the reset checks (ShellGame's constructor takes seconds); a
    LIBERO suite pinned to one task, so that it keeps one scene (about 1 GB) built."""
    if env_id not in _ENVS:
        libero = task_spec(env_id).simulator == "libero"
        _ENVS[env_id] = gym.make(env_id, **({"task_id": 0, "max_task_envs": 1} if libero else {}))
        _ENVS[env_id].reset(seed=0)
    return _ENVS[env_id]


@pytest.fixture(scope="module", autouse=True)
def _close_envs():
    yield
    for e in _ENVS.values():
        e.close()
    _ENVS.clear()


SEED_RULE = r"seed must be None or an integer in \[0, 2\*\*32\), "


@pytest.mark.parametrize("env_id", task_params())
@pytest.mark.parametrize("seed", [2**32, 2**64, -1, True, False, 1.5, 7.0, "7", np.float64(3.0)],
                         ids=repr)
def test_bad_seed(env_id, seed):
    with pytest.raises(ValueError, match=SEED_RULE + _got(seed)):
        _env(env_id).reset(seed=seed)


@pytest.mark.parametrize("env_id", task_params())
def test_seed_rule_accepts_numpy_ints_and_the_range_end(env_id):
    env = _env(env_id)
    a, _ = env.reset(seed=1_000_007)
    b, _ = env.reset(seed=np.int64(1_000_007))
    np.testing.assert_array_equal(a["proprio"], b["proprio"])  # same seed, same episode
    env.reset(seed=2**32 - 1)
    env.reset(seed=None)


OPTION_KEY = {"TFP/ObjectSwap-v0": ("red_on", "pad_a"), "TFP/CountingPickPlace-v0": ("n_target", 2),
              "TFP/ObjectSwap-v1": ("red_on", "pad_a"), "TFP/ObjectSwap-v2": ("red_on", "pad_a"),
              "TFP/CountingPickPlace-v1": ("n_target", 2), "TFP/CountingPickPlace-v2": ("n_target", 2),
              "TFP/ShellGameTouch-v0": ("ball_mug", 1), "TFP/OccludedIntercept-v0": ("speed", 0.07),
              **{f"TFP/LIBERO-{s}-v0": ("init_state", 3) for s in ("Spatial", "Object", "Goal", "Long")}}


@pytest.mark.parametrize("env_id", task_params())
@pytest.mark.parametrize("kind", ["str", "pairs", "int", "zero", "empty_str"])
def test_options_must_be_a_dict(env_id, kind):
    key, value = OPTION_KEY[env_id]
    options = {"str": key, "pairs": [(key, value)], "int": 3, "zero": 0, "empty_str": ""}[kind]
    with pytest.raises(ValueError, match=r"reset options must be a dict \(option name -> value\) or None, "
                                         + re.escape(f"got {type(options).__name__} {options!r}")):
        _env(env_id).reset(seed=0, options=options)


@pytest.mark.parametrize("options, match", [
    ({"n_target": 2.7}, r"option n_target must be an integer one of \(1, 2, 3\), " + _got(2.7)),
    ({"n_target": True}, r"option n_target must be an integer one of \(1, 2, 3\), " + _got(True)),
    ({"n_target": "2"}, r"option n_target must be an integer one of \(1, 2, 3\), " + _got("2")),
    ({"n_target": None}, r"option n_target must be an integer one of \(1, 2, 3\), " + _got(None)),
    ({"n_target": 2.0}, r"option n_target must be an integer one of \(1, 2, 3\), " + _got(2.0)),
    ({"n_target": 0}, r"option n_target must be one of \(1, 2, 3\), " + _got(0)),
    ({"n_target": 2, "n_supply": 4.5}, r"option n_supply must be an integer in \(n_target, 6\], " + _got(4.5)),
    ({"n_target": 2, "n_supply": True}, r"option n_supply must be an integer in \(n_target, 6\], " + _got(True)),
    ({"n_target": 2, "n_supply": "4"}, r"option n_supply must be an integer in \(n_target, 6\], " + _got("4")),
    ({"n_target": 1, "n_supply": 3, "blocks_in_bin": 0.5},
     r"option blocks_in_bin must be an integer in \[0, 6 - n_supply\], " + _got(0.5)),
    ({"n_target": 1, "n_supply": 3, "blocks_in_bin": True},
     r"option blocks_in_bin must be an integer in \[0, 6 - n_supply\], " + _got(True)),
    ({"n_target": 1, "n_supply": 3, "blocks_in_bin": "1"},
     r"option blocks_in_bin must be an integer in \[0, 6 - n_supply\], " + _got("1")),
    ({"n_target": 1, "n_supply": 3, "blocks_in_bin": -1}, r"option blocks_in_bin must be in \[0, 3\]"),
], ids=lambda v: repr(v) if isinstance(v, dict) else "")
def test_counting_option_types(options, match):
    with pytest.raises(ValueError, match=match):
        _env("TFP/CountingPickPlace-v0").reset(seed=0, options=options)


def test_counting_options_take_numpy_ints():
    env = _env("TFP/CountingPickPlace-v0")
    obs_np, info = env.reset(seed=3, options={"n_target": np.int64(2), "n_supply": np.int32(4),
                                               "blocks_in_bin": np.int64(1)})
    assert (info["n_target"], info["n_supply"]) == (2, 4)
    obs_py, _ = env.reset(seed=3, options={"n_target": 2, "n_supply": 4, "blocks_in_bin": 1})
    np.testing.assert_array_equal(obs_np["objects"], obs_py["objects"])


def test_object_swap_red_on_type():
    with pytest.raises(ValueError, match=r"option red_on must be 'pad_a' or 'pad_b', got \['pad_a'\]"):
        _env("TFP/ObjectSwap-v0").reset(seed=0, options={"red_on": ["pad_a"]})


@pytest.mark.maniskill
@pytest.mark.parametrize("mug", [1.0, 2.5, True, False, "1", 3, -1, np.float64(0.0)], ids=repr)
def test_shell_game_ball_mug_type(mug):
    with pytest.raises(ValueError, match=r"reset option ball_mug must be an integer 0, 1 or 2 "
                                         r"\(left, centre, right\), " + _got(mug)):
        _env("TFP/ShellGameTouch-v0").reset(seed=0, options={"ball_mug": mug})


@pytest.mark.maniskill
def test_shell_game_ball_mug_numpy_int():
    _, info = _env("TFP/ShellGameTouch-v0").reset(seed=0, options={"ball_mug": np.int64(2)})
    assert info["oracle_info"] == 2
