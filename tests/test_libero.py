"""The LIBERO suites on LIBERO's own code and assets: the seed -> episode protocol, resets
without rebuilding that restore everything, the caller's global RNG left alone, the start
fixes (premise), upright cameras, the scripted expert, and the harness on the suite."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest

import tfp_bench  # noqa: F401  (registers the ids)
from tfp_bench.envs import expert_rng, make_expert
from tfp_bench.protocol import TEST_SEED_START

pytestmark = pytest.mark.libero

SPATIAL, OBJECT, LONG = "TFP/LIBERO-Spatial-v0", "TFP/LIBERO-Object-v0", "TFP/LIBERO-Long-v0"


def _state(env) -> dict[str, np.ndarray]:
    d = env.unwrapped.sim_env.sim.data
    return {"qpos": np.array(d.qpos), "qvel": np.array(d.qvel), "warm": np.array(d.qacc_warmstart),
            "body_pos": np.array(env.unwrapped.sim_env.sim.model.body_pos)}


def test_the_four_suites_register_with_their_budgets_and_instructions():
    budgets = {SPATIAL: 220, OBJECT: 280, "TFP/LIBERO-Goal-v0": 300, LONG: 520}
    for env_id, steps in budgets.items():
        env = gym.make(env_id, task_id=0)
        assert env.spec.max_episode_steps == steps
        assert env.action_space.shape == (7,) and float(env.action_space.low[0]) == -1.0
        assert env.observation_space["proprio"].shape == (8,)
        env.close()
    env = gym.make(SPATIAL, task_id=0)
    obs, info = env.reset(seed=TEST_SEED_START)
    assert obs["instruction"] == "pick up the black bowl between the plate and the ramekin and place it on the plate"
    assert obs in env.observation_space
    assert {k: info[k] for k in ("suite", "task_id", "init_state", "success")} == {
        "suite": "spatial", "task_id": 0, "init_state": 0, "success": False}
    env.close()


def test_seeds_pick_tasks_and_init_states_and_training_seeds_never_run_a_stored_state():
    env = gym.make(SPATIAL)   # the whole suite: the seed picks the task
    _, info = env.reset(seed=TEST_SEED_START + 23)
    assert (info["task_id"], info["init_state"]) == (3, 2)
    _, info = env.reset(seed=13)
    assert (info["task_id"], info["init_state"]) == (3, -1)   # a sampled layout, not a test state
    _, info = env.reset(seed=13, options={"init_state": 7})
    assert (info["task_id"], info["init_state"]) == (3, 7)
    with pytest.raises(ValueError, match=r"init_state must be an integer 0-49, got 50"):
        env.reset(seed=1, options={"init_state": 50})
    with pytest.raises(ValueError, match=r"unknown reset option\(s\) \['task'\]"):
        env.reset(seed=1, options={"task": 2})
    env.close()
    with pytest.raises(ValueError, match=r"task_id must be None or an integer 0-9, got 10"):
        gym.make(SPATIAL, task_id=10)
    with pytest.raises(ValueError, match=r"image_size must be \(height, width\) integers in \[16, 1024\]"):
        gym.make(SPATIAL, image_size=8)


def test_a_reset_restores_everything_an_episode_changed():
    """Resets re-pose the scene (hard_reset=False): after another episode the same seed
    gives the same start, bit for bit, as a new env; the caller's global RNG is untouched."""
    fresh = gym.make(SPATIAL, task_id=2)
    obs_a, _ = fresh.reset(seed=TEST_SEED_START + 4)
    state_a = _state(fresh)
    used = gym.make(SPATIAL, task_id=2)
    used.reset(seed=9)                     # a different (sampled) start first
    rng = np.random.default_rng(0)
    for _ in range(30):                    # move the arm, close the gripper, push things
        used.step(rng.uniform(-1, 1, 7))
    np.random.seed(123)
    before = np.random.get_state()[1].copy()
    obs_b, _ = used.reset(seed=TEST_SEED_START + 4)
    assert np.array_equal(np.random.get_state()[1], before)   # LIBERO's global draws are seeded and undone
    for k in ("proprio", "objects"):
        assert np.array_equal(obs_a[k], obs_b[k]), k
    for k, v in _state(used).items():
        assert np.array_equal(v, state_a[k]), k
    fresh.close()
    used.close()


def test_the_start_fixes_restore_the_premise_that_mujoco_3_4_breaks():
    from tfp_bench.envs.libero.premise import check_premise

    plain = gym.make(SPATIAL, task_id=5, fixes=False)
    plain.reset(seed=TEST_SEED_START)
    p = check_premise(plain.unwrapped)
    assert not p.holds and ("on", "akita_black_bowl_1", "glazed_rim_porcelain_ramekin_1") in p.failed_relations
    fixed = gym.make(SPATIAL, task_id=5)
    fixed.reset(seed=TEST_SEED_START)
    assert check_premise(fixed.unwrapped).holds
    long = gym.make(LONG, task_id=0)
    _, info = long.reset(seed=TEST_SEED_START)
    assert check_premise(long.unwrapped).holds and info["settle_steps"] > 0   # the thrown objects came to rest
    for env in (plain, fixed, long):
        env.close()


def test_the_committed_premise_survey_covers_every_start():
    from pathlib import Path

    text = (Path(__file__).parents[1] / "docs" / "libero_premise.txt").read_text()
    assert "fixed: premise holds in 2000/2000 starts" in text
    assert text.count(" task ") == 40


@pytest.mark.slow
def test_rgb_cameras_are_upright_and_distinct():
    env = gym.make(OBJECT, task_id=0, obs_mode="rgb", image_size=(48, 64))
    obs, _ = env.reset(seed=TEST_SEED_START)
    assert obs["front_rgb"].shape == (48, 64, 3) and obs["wrist_rgb"].dtype == np.uint8
    assert "objects" not in obs and obs["front_rgb"].std() > 5
    assert not np.array_equal(obs["front_rgb"], obs["wrist_rgb"])
    # upright: LIBERO's raw render (OpenGL's origin, bottom-left) is the observation turned 180 degrees
    raw = env.unwrapped.sim_env.sim.render(camera_name="agentview", height=48, width=64).astype(float)
    front = obs["front_rgb"].astype(float)
    assert np.abs(front - raw[::-1, ::-1]).mean() < 1.0
    assert np.abs(front - raw).mean() > 10
    env.close()


@pytest.mark.slow
def test_the_expert_puts_the_soup_in_the_basket():
    env = gym.make(OBJECT, task_id=0)
    seed = TEST_SEED_START
    env.reset(seed=seed)
    expert = make_expert(OBJECT, expert_rng(seed))
    expert.reset(env)
    for step in range(env.spec.max_episode_steps):
        _, reward, terminated, _, info = env.step(expert.act(env))
        if terminated:
            break
    assert info["success"] and reward == 1.0 and step < 200
    env.close()


@pytest.mark.slow
def test_the_oracle_runs_through_the_executor_on_the_suite(tmp_path):
    from tfp_bench.evaluation import EvalConfig, evaluate

    cfg = EvalConfig(env_id=OBJECT, agent="oracle", episodes=2, workers=1)
    results = evaluate(cfg, tmp_path / "run")
    tasks = [e.get("task_id") for e in results["episodes"]]
    assert results["summary"]["episodes"] == 2 and results["summary"]["successes"] >= 1
    assert json.loads((tmp_path / "run" / "results.json").read_text())["env"]["id"] == OBJECT
    assert tasks in ([0, 1], [None, None])
