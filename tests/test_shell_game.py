"""TFP/ShellGameTouch-v0 on the real ManiSkill3 simulator (CPU PhysX, SAPIEN on Vulkan).

Skipped with a reason where mani-skill or a Vulkan device is missing, unless
TFP_REQUIRE_SIMULATORS=1 (set by .ci/run), which turns the skip into a failure.
"""

from __future__ import annotations

import os
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import tfp_bench  # noqa: F401
from tfp_bench.envs import expert_rng, make_expert

from .conftest import simulator_ready

ENV_ID = "TFP/ShellGameTouch-v0"


_READY, _WHY = simulator_ready("maniskill")
pytestmark = pytest.mark.maniskill
if not _READY:
    if os.environ.get("TFP_REQUIRE_SIMULATORS") == "1":
        raise RuntimeError(f"TFP_REQUIRE_SIMULATORS=1 but ManiSkill cannot run here: {_WHY}")
    pytest.skip(f"ManiSkill unavailable: {_WHY}", allow_module_level=True)

ZERO = np.array([0.0, 0.0, 0.0, 1.0], dtype=np.float32)


@pytest.fixture(scope="module")
def env():
    e = gym.make(ENV_ID, obs_mode="state")
    yield e
    e.close()


@pytest.fixture(scope="module")
def rgb_env():
    e = gym.make(ENV_ID, obs_mode="state+rgb")
    yield e
    e.close()


def _rollout(env, seed, n, options=None, actions=None):
    obs, info = env.reset(seed=seed, options=options)
    out = [(obs, info)]
    for t in range(n):
        obs, r, term, trunc, info = env.step(ZERO if actions is None else actions[t])
        out.append((obs, info))
        if term or trunc:
            break
    return out


def test_check_env_state(env):
    check_env(env.unwrapped, skip_render_check=True)


@pytest.mark.slow
def test_check_env_rgb(rgb_env):
    check_env(rgb_env.unwrapped, skip_render_check=True)
    obs, _ = rgb_env.reset(seed=0)
    assert obs["base_rgb"].shape == (128, 128, 3) and obs["hand_rgb"].shape == (128, 128, 3)
    assert obs["base_rgb"].dtype == np.uint8


def test_same_seed_same_episode_whatever_ran_before(env):
    """Bit-identical episodes for a seed, also after other episodes with contacts (the
    arm is pushed down into the table and mugs), so results never depend on the order a
    worker runs its seeds in."""
    rng = np.random.default_rng(0)
    actions = rng.uniform(-0.3, 0.3, size=(60, 4)).astype(np.float32)
    actions[:, 2] = -0.15       # steadily down: the hand ends up pressing on the table / mugs
    actions[:, 3] = 1.0
    a = _rollout(env, 11, 60, actions=actions)
    _rollout(env, 12, 60, actions=actions[::-1].copy())
    b = _rollout(env, 11, 60, actions=actions)
    assert len(a) == len(b) == 61
    for (oa, ia), (ob, ib) in zip(a, b):
        for k in oa:
            if k != "instruction":
                np.testing.assert_array_equal(oa[k], ob[k], err_msg=k)
        assert ia == ib
    c = _rollout(env, 12, 3, actions=actions)
    assert not np.array_equal(a[0][0]["ball"], c[0][0]["ball"])


def test_cue_timing_and_masking(env):
    steps = _rollout(env, 3, 8)
    for t, (obs, info) in enumerate(steps):
        visible = t < 5
        assert obs["ball_visible"][0] == float(visible)
        assert info["ball_hidden"] == (not visible)
        if visible:
            assert obs["ball"][2] == pytest.approx(0.02, abs=1e-5)
            assert not obs["mugs"].any()                      # mugs out of the scene
        else:
            assert not obs["ball"].any()
            np.testing.assert_allclose(obs["mugs"][:, 2], 0.04, atol=1e-6)
            np.testing.assert_allclose(np.diff(obs["mugs"][:, 1]), 0.2, atol=1e-6)
    ball = steps[0][0]["ball"]
    mug = steps[6][0]["mugs"][steps[0][1]["oracle_info"]]
    np.testing.assert_allclose(ball[:2], mug[:2], atol=1e-6)   # the ball is under the oracle's mug


def test_state_carries_no_answer_after_the_cue(env):
    runs = [_rollout(env, 5, 12, options={"ball_mug": k}) for k in range(3)]
    assert [r[0][1]["oracle_info"] for r in runs] == [0, 1, 2]
    assert not np.array_equal(runs[0][0][0]["ball"], runs[1][0][0]["ball"])   # the cue differs...
    for t in range(5, 13):
        for k in (1, 2):
            for key in ("proprio", "tcp_pose", "mugs", "ball", "ball_visible"):
                np.testing.assert_allclose(runs[0][t][0][key], runs[k][t][0][key], atol=1e-9, err_msg=key)


def test_truncation_at_90_steps_without_touch(env):
    steps = _rollout(env, 1, 200)
    assert len(steps) == 91
    assert not steps[-1][1]["success"] and steps[-1][1]["failure_tag"] == "Exec"


def _drive(env, seed, mug: int | None):
    """The expert's episode; ``mug`` overrides which mug it touches (a wrong one)."""
    obs, info = env.reset(seed=seed)
    expert = make_expert(ENV_ID, expert_rng(seed))
    if mug is not None:
        true = env.unwrapped.task.oracle_info.clone()
        env.unwrapped.task.oracle_info[:] = mug
        expert.reset(env)
        env.unwrapped.task.oracle_info[:] = true
    else:
        expert.reset(env)
    hist = [(obs, info)]
    for _ in range(90):
        obs, r, term, trunc, info = env.step(expert.act(env))
        hist.append((obs, info))
        if term or trunc:
            break
    return hist


def test_success_needs_radius_static_and_the_right_mug(env):
    hist = _drive(env, 2, None)
    assert hist[-1][1]["success"] and len(hist) < 91
    for obs, info in hist:
        mug = obs["mugs"][info["oracle_info"], :3]
        dist = np.linalg.norm(obs["tcp_pose"][:3] - mug)
        static = np.abs(obs["proprio"][9:16]).max() <= 0.2
        expected = bool(info["ball_hidden"] and dist <= 0.08 and static)
        assert info["success"] == expected, (dist, static)
    # a moving arm inside the radius is not a success: the step before success was inside
    inside_moving = [i for o, i in hist if i["touched"] and not i["robot_static"]]
    assert inside_moving, "the expert's approach should cross the radius while still moving"
    assert not any(i["success"] for i in inside_moving)
    wrong_answer = (hist[0][1]["oracle_info"] + 1) % 3
    wrong = _drive(env, 2, wrong_answer)
    assert len(wrong) == 91 and not wrong[-1][1]["success"]
    assert wrong[-1][1]["failure_tag"] == "Target" and wrong[-1][1]["near_wrong_mug"]


@pytest.mark.slow
def test_rgb_shows_the_ball_only_during_the_cue(rgb_env):
    runs = [_rollout(rgb_env, 4, 6, options={"ball_mug": k}) for k in range(3)]

    def red(img):   # pixels of the red ball (the wooden table has R - max(G, B) <= ~112)
        img = img.astype(int)
        return int((img[..., 0] - np.maximum(img[..., 1], img[..., 2]) > 130).sum())

    for k in range(3):
        for t in range(5):
            assert red(runs[k][t][0]["base_rgb"]) >= 5 and red(runs[k][t][0]["hand_rgb"]) >= 20, (k, t)
        for t in (5, 6):
            assert red(runs[k][t][0]["base_rgb"]) == 0 and red(runs[k][t][0]["hand_rgb"]) == 0, (k, t)
    for cam in ("base_rgb", "hand_rgb"):
        assert not np.array_equal(runs[0][0][0][cam], runs[2][0][0][cam])   # the cue differs
        for t in (5, 6):   # after the cue the frames are identical whatever the answer
            np.testing.assert_array_equal(runs[0][t][0][cam], runs[1][t][0][cam])
            np.testing.assert_array_equal(runs[0][t][0][cam], runs[2][t][0][cam])


@pytest.mark.parametrize("mode, at_success", [("dense", 3.0), ("normalized_dense", 1.0), ("sparse", 1.0)])
def test_reward_modes(mode, at_success):
    e = gym.make(ENV_ID, reward_mode=mode)
    e.reset(seed=2)
    expert = make_expert(ENV_ID, expert_rng(2))
    expert.reset(e)
    rewards = []
    for _ in range(90):
        _, r, term, trunc, info = e.step(expert.act(e))
        rewards.append(r)
        if term or trunc:
            break
    e.close()
    assert info["success"] and rewards[-1] == pytest.approx(at_success)
    assert rewards[:4] == [0.0] * 4                      # nothing to earn while the ball is shown
    if mode != "sparse":
        assert 0 < rewards[10] < rewards[-1]


def test_bad_input(env):
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(4,\)"):
        env.step(np.zeros(7))
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.array([np.nan, 0, 0, 1]))
    with pytest.raises(ValueError, match="ball_mug"):
        env.reset(seed=0, options={"ball_mug": 3})
    with pytest.raises(ValueError, match="valid options"):
        env.reset(seed=0, options={"cup": 1})
    with pytest.raises(ValueError, match="valid obs modes"):
        gym.make(ENV_ID, obs_mode="depth")
    with pytest.raises(ValueError, match="unknown reward_mode"):
        gym.make(ENV_ID, reward_mode="shaped")
    with pytest.raises(ValueError, match="unknown control_mode"):
        gym.make(ENV_ID, control_mode="pd_ee_pose")


def test_no_vulkan_is_a_clear_error():
    code = ("import gymnasium as gym, tfp_bench\n"
            "try:\n    gym.make('TFP/ShellGameTouch-v0')\n"
            "except RuntimeError as e:\n    print('ERR', e)\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                          env={**os.environ, "VK_ICD_FILENAMES": "/nonexistent_icd.json"})
    assert "ERR TFP/ShellGameTouch-v0 cannot start: no usable Vulkan device" in proc.stdout, proc.stderr[-2000:]
    assert "mesa-vulkan-drivers" in proc.stdout


@pytest.mark.slow
def test_expert_succeeds_on_100_seeds(env):
    wins = sum(_drive(env, seed, None)[-1][1]["success"] for seed in range(100))
    assert wins >= 98


def test_maniskill_native_id_runs_batched_api():
    """The ManiSkill task itself (torch, batched API) as ManiSkill users make it."""
    import torch

    import tfp_bench.envs.shell_game.task as task

    e = gym.make(task.MANISKILL_ID, obs_mode="state", control_mode="pd_ee_target_delta_pos")
    obs, info = e.reset(seed=0)
    assert obs.shape == (1, 57) and int(info["oracle_info"][0]) in (0, 1, 2)
    for _ in range(5):
        obs, reward, term, trunc, info = e.step(torch.zeros(1, 4))
    assert bool(info["ball_hidden"][0]) and obs.shape == (1, 57)
    assert float(reward[0]) > 0      # the dense reward starts at step 5
    e.close()


def test_collect_train_and_evaluate_a_memory_agent(tmp_path):
    """Demos -> EATB training -> a learned agent through the executor: the 4-D delta
    actions are predicted as they are (no joint-relative chunks)."""
    import torch

    from tfp_bench.agents.checkpoint import load_checkpoint
    from tfp_bench.training.dataset import collect
    from tfp_bench.harness.executor import ExecutorConfig
    from tfp_bench.harness.session import Session
    from tfp_bench.training.train import TrainConfig, train

    demos = tmp_path / "demos"
    collect(ENV_ID, 2, demos)
    tiny = {"d_h": 16, "d_x": 16, "enc_hidden": 16, "dec_width": 16, "dec_blocks": 1}
    ck = train(demos, "tfp", tmp_path / "tfp.pt", TrainConfig(steps=4, batch_episodes=2, unroll=3, log_every=2),
               policy_overrides=tiny)
    cfg = load_checkpoint(ck, agent="tfp", env_id=ENV_ID, track="state")["policy_config"]
    assert cfg["action_dim"] == 4 and cfg["relative_actions"] is False
    s = Session.build(ENV_ID, "state", "tfp", ExecutorConfig(), {"checkpoint": str(ck)})
    rec_a, td_a = s.run_episode(1_000_000)
    rec_b, td_b = s.run_episode(1_000_000)
    assert rec_a == rec_b and torch.equal(td_a.get("action"), td_b.get("action"))
    assert td_a.get("action").shape[-2:] == (10, 4)
    s.close()


@pytest.mark.slow
def test_evaluation_results_do_not_depend_on_workers(tmp_path):
    """Random chunks hit the table and mugs; the results file is the same for 1 or 2
    workers (seed order per worker differs) and for a rerun."""
    from tfp_bench.harness.evaluation import EvalConfig, evaluate

    def strip(doc):
        return {k: v for k, v in doc.items() if k != "created"}

    a = evaluate(EvalConfig(env_id=ENV_ID, agent="random", episodes=3), tmp_path / "a")
    b = evaluate(EvalConfig(env_id=ENV_ID, agent="random", episodes=3, workers=2), tmp_path / "b")
    assert strip(a) == strip(b)
    assert [e["steps"] for e in a["episodes"]] == [90, 90, 90]


@pytest.mark.slow
def test_oracle_through_the_adaptive_executor(tmp_path):
    from tfp_bench.harness.evaluation import EvalConfig, evaluate

    # 30 episodes, not 100: the expert's own rate is test_expert_succeeds_on_100_seeds's;
    # this checks that the executor keeps it (at most one failure) and cuts chunks irregularly
    doc = evaluate(EvalConfig(env_id=ENV_ID, agent="oracle", episodes=30, workers=2), tmp_path)
    assert doc["summary"]["episodes"] == 30 and doc["summary"]["successes"] >= 29
    cvs = [e["dt_cv"] for e in doc["episodes"]]
    assert sum(cv > 0 for cv in cvs) >= 27     # irregular query intervals in nearly every episode


@pytest.mark.slow
def test_perturbations_camera_language_and_noise_apply_and_a_clean_reset_undoes_them():
    seed = 1_000_003
    clean = gym.make("TFP/ShellGameTouch-v0", obs_mode="rgb")
    c, _ = clean.reset(seed=seed)
    clean.close()
    env = gym.make("TFP/ShellGameTouch-v0", obs_mode="rgb", perturbation="noise:3")
    for dim in ("camera", "noise", "language"):
        o, info = env.reset(seed=seed, options={"perturbation": f"{dim}:4"})
        assert info["perturbation"]["dim"] == dim
        assert np.array_equal(o["hand_rgb"], c["hand_rgb"])   # the static camera only
        assert np.array_equal(o["base_rgb"], c["base_rgb"]) == (dim == "language")
        assert (o["instruction"] != c["instruction"]) == (dim == "language")
        assert np.array_equal(o["proprio"], c["proprio"])
    o, info = env.reset(seed=seed, options={"perturbation": None})
    assert "perturbation" not in info and all(np.array_equal(np.asarray(o[k]), np.asarray(c[k])) for k in c)
    env.close()


@pytest.mark.parametrize("dim, rebuild", [("light", True), ("light", False), ("background", False)])
def test_light_and_background_change_both_cameras_and_a_clean_reset_restores_them(dim, rebuild):
    """Both are built with the scene (lights; the table's and ground's textures, tinted),
    so a change rebuilds it, also with ``rebuild_on_reset=False``."""
    seed = 1_000_003
    env = gym.make("TFP/ShellGameTouch-v0", obs_mode="rgb", rebuild_on_reset=rebuild)
    c, _ = env.reset(seed=seed)
    brightness = []
    for level in (1, 5):
        o, info = env.reset(seed=seed, options={"perturbation": f"{dim}:{level}"})
        p = info["perturbation"]
        assert p["dim"] == dim
        if dim == "light":
            assert abs(p["ambient"] - 0.3 * p["scale"]) < 1e-6
        else:   # each tint is a colour at the drawn RGB distance from white
            assert len(p["colours"]) == 2
            for tint in p["colours"]:
                assert abs(np.linalg.norm(1.0 - np.asarray(tint)) - p["magnitude"]) < 1e-5
        for cam in ("base_rgb", "hand_rgb"):   # a light reaches every camera
            assert not np.array_equal(o[cam], c[cam]), (level, cam)
        np.testing.assert_array_equal(o["proprio"], c["proprio"])
        assert o["instruction"] == c["instruction"]
        brightness.append((np.abs(o["base_rgb"].astype(int) - c["base_rgb"]).mean(), p["magnitude"]))
    assert brightness[0][0] < brightness[1][0] and brightness[0][1] < brightness[1][1]   # more light change, more change
    o, info = env.reset(seed=seed)
    assert "perturbation" not in info and all(np.array_equal(np.asarray(o[k]), np.asarray(c[k])) for k in c)
    env.close()


def test_robot_and_layout_perturbations_move_the_start_and_the_mugs_only():
    seed = 1_000_005
    env = gym.make("TFP/ShellGameTouch-v0", obs_mode="state")
    c, _ = env.reset(seed=seed)
    mugs0, ball0 = env.unwrapped.mug_positions(), env.unwrapped.ball_position()
    applied = []
    for level in (1, 3, 5):
        o, info = env.reset(seed=seed, options={"perturbation": f"robot:{level}"})
        p = info["perturbation"]
        dq = o["proprio"][:7] - c["proprio"][:7]
        np.testing.assert_allclose(np.linalg.norm(dq), p["applied_rad"], atol=1e-5)
        assert 0.1 * (level - 1) < p["applied_rad"] <= 0.1 * level
        np.testing.assert_array_equal(env.unwrapped.mug_positions(), mugs0)
        assert o["instruction"] == c["instruction"] and env.unwrapped.tcp_position()[2] > 0.15
        applied.append(p["applied_rad"])
    assert applied == sorted(applied)
    for level in (1, 5):
        o, info = env.reset(seed=seed, options={"perturbation": f"layout:{level}"})
        shift = np.asarray(info["perturbation"]["shift"])
        np.testing.assert_allclose(env.unwrapped.mug_positions()[:, :2] - mugs0[:, :2], np.tile(shift, (3, 1)), atol=1e-6)
        np.testing.assert_allclose(env.unwrapped.ball_position()[:2] - ball0[:2], shift, atol=1e-6)
        np.testing.assert_array_equal(o["proprio"], c["proprio"])
    o, _ = env.reset(seed=seed)  # a clean reset undoes both
    assert all(np.array_equal(np.asarray(o[k]), np.asarray(c[k])) for k in c)
    env.close()


@pytest.mark.slow
def test_the_oracle_solves_perturbed_robot_and_layout_episodes(tmp_path):
    from tfp_bench.harness.evaluation import EvalConfig, evaluate

    for p in ("robot:5", "layout:5"):
        doc = evaluate(EvalConfig(env_id=ENV_ID, agent="oracle", episodes=6, workers=1, perturbation=p), tmp_path / p)
        assert doc["summary"]["successes"] >= 5, p
