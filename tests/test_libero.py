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
from tfp_bench.core.seeds import TEST_SEED_START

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


_REPLAY_SCRIPT = """
import hashlib, sys
import gymnasium as gym, numpy as np
import tfp_bench
env = gym.make(sys.argv[1])
for s in map(int, sys.argv[2].split(",")):
    env.reset(seed=s)
d = env.unwrapped.sim_env.sim.data
print(hashlib.sha256(np.ascontiguousarray(np.r_[d.qpos, d.qvel]).tobytes()).hexdigest())
"""


@pytest.mark.slow
def test_a_training_seed_replays_across_processes():
    """A training seed's sampled layout is the seed's, in any process: alone, after another
    task's scene was built and reset first, and under another hash seed (two processes)."""
    import os
    import subprocess
    import sys

    def run(seeds: str, hash_seed: str) -> str:
        env = {**os.environ, "PYTHONHASHSEED": hash_seed}
        out = subprocess.run([sys.executable, "-c", _REPLAY_SCRIPT, SPATIAL, seeds], env=env, check=True,
                             capture_output=True, text=True, timeout=600)
        return out.stdout.strip().splitlines()[-1]

    alone, after_another = run("17", "1"), run("3,17", "2")
    assert alone == after_another, "training seed 17 gave two layouts"


@pytest.mark.slow
def test_seeds_pick_tasks_and_init_states_and_training_seeds_never_run_a_stored_state():
    env = gym.make(SPATIAL)   # the whole suite: the seed picks the task
    _, info = env.reset(seed=TEST_SEED_START + 23)
    assert (info["task_id"], info["init_state"]) == (2, 3)
    _, info = env.reset(seed=31)
    assert (info["task_id"], info["init_state"]) == (3, -1)   # a sampled layout, not a test state
    _, info = env.reset(seed=31, options={"init_state": 7})
    assert (info["task_id"], info["init_state"]) == (3, 7)
    assert len(env.unwrapped._envs) == 2                      # tasks 2 and 3 built, at most max_task_envs kept
    env.reset(seed=TEST_SEED_START + 45)                      # task 4: task 2's env is closed
    assert sorted(env.unwrapped._envs) == [3, 4]
    with pytest.raises(ValueError, match=r"init_state must be an integer 0-49, got 50"):
        env.reset(seed=1, options={"init_state": 50})
    with pytest.raises(ValueError, match=r"unknown reset option\(s\) \['task'\]"):
        env.reset(seed=1, options={"task": 2})
    env.close()
    with pytest.raises(ValueError, match=r"task_id must be None or an integer 0-9, got 10"):
        gym.make(SPATIAL, task_id=10)
    with pytest.raises(ValueError, match=r"image_size must be \(height, width\) integers in \[16, 1024\]"):
        gym.make(SPATIAL, image_size=8)


@pytest.mark.slow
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


@pytest.mark.slow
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
@pytest.mark.parametrize("env_id, task_id, init_state", [
    (OBJECT, 0, 0),     # alphabet soup into the basket
    (OBJECT, 1, 1),     # a flat box beside a tall can: the hand turns to clear the can
    (SPATIAL, 4, 0),    # a bowl in an open drawer: the rim grasp on the side the drawer's walls leave free
])
def test_the_expert_solves_the_starts_that_need_its_grasp_choices(env_id, task_id, init_state):
    env = gym.make(env_id, task_id=task_id)
    seed = TEST_SEED_START + init_state
    _, info = env.reset(seed=seed)
    assert info["init_state"] == init_state
    expert = make_expert(env_id, expert_rng(seed))
    expert.reset(env)
    for step in range(env.spec.max_episode_steps):
        _, reward, terminated, _, info = env.step(expert.act(env))
        if terminated:
            break
    assert info["success"] and reward == 1.0 and step < 200
    env.close()


@pytest.mark.slow
def test_the_oracle_runs_through_the_executor_on_the_suite(tmp_path):
    from tfp_bench.harness.evaluation import EvalConfig, evaluate

    cfg = EvalConfig(env_id=OBJECT, agent="oracle", episodes=2, workers=1)
    results = evaluate(cfg, tmp_path / "run")
    tasks = [e.get("task_id") for e in results["episodes"]]
    assert results["summary"]["episodes"] == 2 and results["summary"]["successes"] >= 1
    assert json.loads((tmp_path / "run" / "results.json").read_text())["env"]["id"] == OBJECT
    assert tasks == [0, 0]   # test seeds go in blocks of ten per task


def _write_official_hdf5(path, env_id: str, task_id: int, n_success_steps: int = 200) -> None:
    """A file in LIBERO's robomimic layout: demo_0 the scripted expert's episode (success),
    demo_1 twenty random actions (no success), each with states before every action,
    recorded as LIBERO records (and replays) a demonstration: from a reset to its first
    state, with no wait steps."""
    import h5py

    env = gym.make(env_id, task_id=task_id)
    u = env.unwrapped
    demos = []
    for policy in ("expert", "random"):
        env.reset(seed=TEST_SEED_START + 3)
        u.reset_to_state(task_id, u.sim_env.sim.get_state().flatten())
        expert = make_expert(env_id, expert_rng(3))
        expert.reset(env)
        rng = np.random.default_rng(1)
        states, actions, dones = [], [], []
        for _ in range(n_success_steps if policy == "expert" else 20):
            states.append(np.array(u.sim_env.sim.get_state().flatten()))
            a = expert.act(env) if policy == "expert" else rng.uniform(-1, 1, 7)
            actions.append(a)
            _, _, terminated, _, info = env.step(a)
            dones.append(int(info["success"]))
            if terminated:
                break
        demos.append((np.array(actions), np.array(states), np.array(dones)))
    with h5py.File(path, "w") as h:
        data = h.create_group("data")
        data.attrs["problem_info"] = json.dumps({"language_instruction": u.tasks[task_id].language,
                                                 "problem_name": "libero_tabletop_manipulation"})
        data.attrs["bddl_file_name"] = u.tasks[task_id].bddl_file
        for i, (actions, states, dones) in enumerate(demos):
            g = data.create_group(f"demo_{i}")
            g.create_dataset("actions", data=actions)
            g.create_dataset("states", data=states)
            g.create_dataset("dones", data=dones)
            g.create_dataset("rewards", data=dones.astype(float))
    env.close()


@pytest.mark.slow
def test_official_hdf5_demonstrations_convert_and_replay_to_their_outcome(tmp_path):
    from tfp_bench.training.dataset import load_dataset
    from tfp_bench.training.hdf5_demos import convert_hdf5

    f = tmp_path / "pick_up_the_alphabet_soup_demo.hdf5"
    _write_official_hdf5(f, OBJECT, 0)
    meta = convert_hdf5([f], OBJECT, tmp_path / "demos")
    demos = meta["source"]["demos"]
    assert [(d["demo"], d["recorded_success"], d["replay_success"]) for d in demos] == [
        ("demo_0", True, True), ("demo_1", False, False)]
    data, meta2 = load_dataset(tmp_path / "demos")
    assert meta2["sha256"] == meta["sha256"] and meta["episodes"] == 2 and meta["schedules"] == ["full"]
    first = data.get("episode") == 0
    steps = demos[0]["steps"]
    assert int(first.sum()) == -(-steps // 10)                      # one query per 10 actions
    assert int(data.get("executed")[first].sum()) == steps          # every recorded action, once
    assert data.get("chunk").shape[1:] == (10, 7) and bool(data.get("is_init")[0])
    assert meta["instructions"] == ["pick up the alphabet soup and place it in the basket"]
    # and the converted dataset trains
    from tfp_bench.training.train import TrainConfig, train
    ck = train(tmp_path / "demos", "tfp", tmp_path / "tfp.pt", TrainConfig(steps=2, batch_episodes=2, unroll=2,
                                                                          log_every=1),
               policy_overrides={"d_h": 16, "d_x": 16, "enc_hidden": 16, "dec_width": 16, "dec_blocks": 1})
    assert ck.exists()


def test_hdf5_files_that_are_not_libero_demos_are_refused_clearly(tmp_path):
    import h5py

    from tfp_bench.training.hdf5_demos import convert_hdf5

    with pytest.raises(ValueError, match=r"no such file \(expected a LIBERO demonstration HDF5 file\)"):
        convert_hdf5([tmp_path / "missing.hdf5"], OBJECT, tmp_path / "out")
    (tmp_path / "text.hdf5").write_text("not hdf5")
    with pytest.raises(ValueError, match=r"text.hdf5: not an HDF5 file"):
        convert_hdf5([tmp_path / "text.hdf5"], OBJECT, tmp_path / "out")
    with h5py.File(tmp_path / "empty.hdf5", "w") as h:
        h.create_group("data").create_group("demo_0").create_dataset("actions", data=np.zeros((3, 7)))
    with pytest.raises(ValueError, match=r"empty.hdf5: data/demo_0 lacks \['states'\]"):
        convert_hdf5([tmp_path / "empty.hdf5"], OBJECT, tmp_path / "out")
    with pytest.raises(ValueError, match=r"the env must be a TFP/LIBERO-\* id, got 'TFP/ObjectSwap-v1'"):
        convert_hdf5([tmp_path / "empty.hdf5"], "TFP/ObjectSwap-v1", tmp_path / "out")
    with h5py.File(tmp_path / "other.hdf5", "w") as h:
        g = h.create_group("data")
        g.attrs["problem_info"] = json.dumps({"language_instruction": "fold the towel"})
        d = g.create_group("demo_0")
        d.create_dataset("actions", data=np.zeros((3, 7)))
        d.create_dataset("states", data=np.zeros((3, 5)))
    with pytest.raises(ValueError, match=r"instruction 'fold the towel'.* are of no task of TFP/LIBERO-Object-v0"):
        convert_hdf5([tmp_path / "other.hdf5"], OBJECT, tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_the_collect_command_converts_hdf5_files_and_says_what_it_needs(tmp_path):
    from typer.testing import CliRunner

    from tfp_bench.cli import app

    runner = CliRunner()
    r = runner.invoke(app, ["collect", "--env", OBJECT, "--from-hdf5"])
    assert r.exit_code != 0 and "--from-hdf5 needs one or more LIBERO demonstration files" in r.output
    r = runner.invoke(app, ["collect", "--env", OBJECT, "a.hdf5"])
    assert r.exit_code != 0 and "collect takes files only with --from-hdf5" in r.output
    r = runner.invoke(app, ["collect", "--env", OBJECT, "--from-hdf5", str(tmp_path / "none.hdf5")])
    assert r.exit_code != 0 and "no such file" in r.output and "Traceback" not in r.output


@pytest.mark.slow
def test_perturbations_apply_on_the_suite_and_a_clean_reset_undoes_them():
    """One scene, every dimension the suites take: image dimensions leave the state alone
    (camera and noise the wrist camera too), robot moves the arm, language only the
    instruction; the same seed draws the same; a clean reset is the clean episode."""
    seed = TEST_SEED_START + 3
    clean = gym.make(OBJECT, task_id=0, obs_mode="state+rgb", image_size=(48, 48))
    c, _ = clean.reset(seed=seed)
    clean.close()
    env = gym.make(OBJECT, task_id=0, obs_mode="state+rgb", image_size=(48, 48), perturbation="camera:4")
    for dim in ("camera", "light", "noise", "robot", "language", "background", "layout"):
        o, info = env.reset(seed=seed, options={"perturbation": f"{dim}:5"})
        p = info["perturbation"]
        assert (p["dim"], p["level"]) == (dim, 5) and 0 < p["magnitude"]
        o2, info2 = env.reset(seed=seed, options={"perturbation": f"{dim}:5"})
        assert info2["perturbation"] == p and np.array_equal(o2["front_rgb"], o["front_rgb"])
        assert (o["instruction"] != c["instruction"]) == (dim == "language")
        if dim in ("camera", "light", "noise", "background"):
            assert np.array_equal(o["proprio"], c["proprio"]) and np.array_equal(o["objects"], c["objects"])
            assert not np.array_equal(o["front_rgb"], c["front_rgb"])
        if dim in ("camera", "noise"):
            assert np.array_equal(o["wrist_rgb"], c["wrist_rgb"])
        if dim == "robot":
            assert p["applied_rad"] > 0.3 and not np.allclose(o["proprio"], c["proprio"], atol=0.02)
        if dim == "layout":   # objects and fixtures (basket included) shifted together, at rest
            shift = np.asarray(p["shift"])
            assert 0.04 < np.linalg.norm(shift) <= 0.05 and info["settle_steps"] < 50
            moved = o["objects"][:, :2] - c["objects"][:, :2]
            rows = c["objects"][:, 7] > 0
            assert np.allclose(moved[rows], shift, atol=5e-3)
    o, info = env.reset(seed=seed, options={"perturbation": None})
    assert "perturbation" not in info
    for key in c:
        assert np.array_equal(np.asarray(o[key]), np.asarray(c[key])), key
    env.close()
