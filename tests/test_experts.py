"""The scripted experts solve their tasks in each control mode, and ObjectSwap's end looks
like a start (tests/test_leaks.py checks the tails on held-out seeds)."""

from __future__ import annotations

import numpy as np
import pytest

from tfp_bench.envs.a1.expert import min_jerk
from tfp_bench.envs.object_swap import PAD_NAMES

from . import conftest
from .conftest import EXPERT_SEEDS, OTHER_MODE_SEEDS, RolloutCache, expert_cases

CASES = expert_cases()  # (env_id, control_mode) of every distinct A1 env
SWAP_CASES = [c for c in CASES if "ObjectSwap" in c.values[0]]


def test_expert_cases_leave_out_only_the_ids_that_replay_another_ids_episodes():
    """Every A1 id is covered in both control modes except CountingPickPlace-v1, which is
    v0 with another default mode and the TCP observed (tests/test_ee_control.py checks that
    it replays v0's episodes)."""
    from tfp_bench.envs import TASKS
    from tfp_bench.envs.a1.ee_control import CONTROL_MODES

    a1 = [s.id for s in TASKS.values() if s.simulator == "mujoco"]
    expected = {(i, m) for i in a1 if i != "TFP/CountingPickPlace-v1" for m in CONTROL_MODES}
    got = [tuple(c.values) for c in CASES]
    assert len(got) == len(set(got)) and set(got) == expected
    assert "TFP/CountingPickPlace-v0" in a1 and "TFP/CountingPickPlace-v1" in a1


def _fake_rollout(env_id, seed, obs_mode="state", control_mode=None):
    obs = {"objects": np.full((2, 8), seed, np.float32), "instruction": f"seed {seed}"}
    info = {"success": seed % 2 == 0, "failure_tag": None if seed % 2 == 0 else "dropped",
            "first_success_step": seed, "in_support": {"red_block": np.True_},
            "object_poses": {"red_block": np.arange(3.0)}, "events": [(1, 2, "grasp")]}
    return obs, {**obs, "objects": obs["objects"] + 1}, info


def test_the_rollout_cache_rolls_each_episode_out_once_and_reads_it_back_everywhere(tmp_path, monkeypatch):
    """Episodes are rolled out once per folder, also by another process's cache (a fresh
    instance here); one another process is rolling out is not taken, the others are; what
    comes back is what was rolled out, arrays as arrays and the info as JSON."""
    from filelock import FileLock

    monkeypatch.setattr(conftest, "rollout_expert", _fake_rollout)
    a = RolloutCache(tmp_path)
    with FileLock(str(a._path("TFP/X-v0", "ee_delta", 1)) + ".lock"):
        assert a._get("TFP/X-v0", "ee_delta", 1, wait=False) is None  # someone else's
        assert a._get("TFP/X-v0", "ee_delta", 0, wait=False) is not None
    assert a.rolled_out == 1
    runs = a.episodes("TFP/X-v0", "ee_delta", [0, 1, 2])
    assert a.rolled_out == 3 and a.episodes("TFP/X-v0", "ee_delta", [0, 1, 2]) == runs
    b = RolloutCache(tmp_path)
    again = b.episodes("TFP/X-v0", "ee_delta", [2, 1, 0]) + b.episodes("TFP/X-v0", None, [0])
    assert b.rolled_out == 1  # only the other control mode's episode
    for seed, (first, last, info) in zip([2, 1, 0], again):
        np.testing.assert_array_equal(first["objects"], np.full((2, 8), seed, np.float32))
        assert last["objects"].dtype == np.float32 and (last["objects"] == seed + 1).all()
        assert first["instruction"] == last["instruction"] == f"seed {seed}"
        assert info == {"success": seed % 2 == 0, "failure_tag": None if seed % 2 == 0 else "dropped",
                        "first_success_step": seed, "in_support": {"red_block": True},
                        "object_poses": {"red_block": [0.0, 1.0, 2.0]}, "events": [[1, 2, "grasp"]]}
    assert not list(tmp_path.glob("*.tmp"))


def test_min_jerk_profile():
    s = min_jerk(10)
    assert s[-1] == 1.0 and np.all(np.diff(s) > 0) and s[0] > 0


@pytest.mark.slow
@pytest.mark.parametrize("env_id,control_mode", CASES)
def test_expert_success_on_fixed_seeds(env_id, control_mode, expert_runs):
    """At least 98% on the 100 held-out seeds in the task's default control mode (24 of 25
    in the other; the oracle entries of the leaderboard measure 100 test seeds each)."""
    runs = expert_runs(env_id, control_mode)
    wins = sum(info["success"] for _, _, info in runs)
    tags = [info["failure_tag"] for _, _, info in runs if not info["success"]]
    assert len(runs) in (len(EXPERT_SEEDS), len(OTHER_MODE_SEEDS))
    assert wins >= len(runs) - max(1, len(runs) // 50), \
        f"{env_id} ({control_mode}): expert solved {wins}/{len(runs)}; failures {tags}"


def test_expert_chunks_are_smooth_and_peek_does_not_consume():
    import gymnasium as gym

    from tfp_bench.envs import expert_rng, make_expert

    env = gym.make("TFP/ObjectSwap-v0")
    env.reset(seed=5)
    expert = make_expert("TFP/ObjectSwap-v0", expert_rng(5))
    expert.reset(env)
    chunk = expert.predict_chunk(env, 40)
    acted = np.stack([expert.act(env) for _ in range(40)])
    np.testing.assert_array_equal(chunk, acted)
    steps = np.abs(np.diff(acted[:, :6], axis=0)).max()
    assert steps < 0.1  # rad per 50 ms control step
    env.close()


@pytest.mark.parametrize("env_id", ["TFP/ObjectSwap-v1", "TFP/CountingPickPlace-v1"])
def test_ee_expert_replays_the_env_target_exactly(env_id):
    """In ee_delta mode the expert's deltas step the env's TCP target through its plan: the
    target it predicts is the env's, bit for bit (a chunk predicted now is what it then
    acts, step by step, while nothing disturbs the env), and no delta is clipped."""
    import gymnasium as gym

    from tfp_bench.envs import expert_rng, make_expert

    env = gym.make(env_id)
    env.reset(seed=7)
    u = env.unwrapped
    expert = make_expert(env_id, expert_rng(7))
    expert.reset(env)
    chunk = expert.predict_chunk(env, 60)
    acted = []
    for _ in range(60):
        acted.append(expert.act(env))
        env.step(acted[-1])
    acted = np.stack(acted)
    np.testing.assert_array_equal(chunk, acted)
    assert chunk.shape == (60, 5) and np.abs(chunk).max() <= 1.0
    assert np.abs(chunk[:, :4]).max() > 0.5  # it moves, near the interface's limits
    expert.reset(env)
    checked = 0
    for _ in range(250):
        env.step(expert.act(env))
        if not expert._queue:  # every planned action executed: the env holds the planned target
            pos, yaw = u.ee_controller.target
            np.testing.assert_array_equal(pos, expert._cmd_pos)
            assert yaw == expert._cmd_yaw
            checked += 1
    assert checked >= 8
    env.close()


@pytest.mark.slow
@pytest.mark.parametrize("env_id,control_mode", CASES)
def test_expert_timing_varies_and_finishes_with_idle_time(env_id, control_mode, expert_runs):
    done = np.array([info["first_success_step"] for _, _, info in expert_runs(env_id, control_mode)
                     if info["success"]])
    assert done.std() > 5, f"expert finish steps barely vary: std {done.std():.1f}"
    # at least 2 s of idle time (1.5 s on ObjectSwap-v2, whose expert sets its drawn final
    # gripper command before the move home: 416 of 450 at worst on the held-out seeds)
    idle = 30 if env_id == "TFP/ObjectSwap-v2" else 40
    assert done.max() <= 450 - idle, f"expert finishes too close to the episode end (step {done.max()})"


def _pad_relative(obs) -> np.ndarray:
    """Per block: (dx, dy) to the nearest pad, and yaw folded into the cube symmetry."""
    pads = obs["fixtures"][:, :2]
    out = []
    for row in obs["objects"]:
        d = row[:2] - pads
        near = d[np.argmin(np.linalg.norm(d, axis=1))]
        w, x, y, z = row[3:7]
        yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        out.append([near[0], near[1], (yaw + np.pi / 4) % (np.pi / 2) - np.pi / 4])
    return np.array(out)


def _ks_statistic(a: np.ndarray, b: np.ndarray) -> float:
    grid = np.sort(np.concatenate([a, b]))
    fa = np.searchsorted(np.sort(a), grid, side="right") / len(a)
    fb = np.searchsorted(np.sort(b), grid, side="right") / len(b)
    return float(np.abs(fa - fb).max())


@pytest.mark.slow
@pytest.mark.parametrize("env_id,control_mode", SWAP_CASES)
def test_object_swap_end_state_matches_start_distribution(env_id, control_mode, expert_runs):
    runs = [r for r in expert_runs(env_id, control_mode) if r[2]["success"]]
    start = np.stack([_pad_relative(f) for f, _, _ in runs]).reshape(-1, 3)
    end = np.stack([_pad_relative(l) for _, l, _ in runs]).reshape(-1, 3)
    n = len(start)
    crit = 1.95 * np.sqrt(2 / n)  # two-sample KS critical value at alpha = 0.001
    for j, name in enumerate(("dx", "dy", "yaw")):
        d = _ks_statistic(start[:, j], end[:, j])
        assert d < crit, f"block {name} on its pad: KS {d:.3f} >= {crit:.3f} (start vs swapped end)"
    arm_start = np.stack([f["proprio"] for f, _, _ in runs])
    arm_end = np.stack([l["proprio"] for _, l, _ in runs])
    crit = 1.95 * np.sqrt(2 / len(arm_start))  # one pose per episode (two blocks above)
    for j in range(arm_start.shape[1]):
        d = _ks_statistic(arm_start[:, j], arm_end[:, j])
        assert d < crit, f"proprio[{j}]: KS {d:.3f} >= {crit:.3f} (start vs end pose)"
    # the pads the blocks stand on are swapped, but a start assignment is random, so both
    # assignments occur among starts and among ends
    assert {r[2]["start_pads"]["red_block"] for r in runs} == {PAD_NAMES[0], PAD_NAMES[1]}
