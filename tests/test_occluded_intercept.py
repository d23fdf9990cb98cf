"""TFP/OccludedIntercept-v0: the hidden puck moves in physical time, the first contact is
the tap, and the scripted references show that elapsed time decides the task."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from tfp_bench.agents.base import AgentContext
from tfp_bench.agents.registry import make_agent
from tfp_bench.agents.intercept import reach_chunk
from tfp_bench.envs.occluded_intercept import COVER_Y0, PUCK_RADIUS, InterceptTiming
from tfp_bench.harness.executor import SCHEDULES, ExecutorConfig
from tfp_bench.harness.session import Session

pytestmark = pytest.mark.mujoco

ENV_ID = "TFP/OccludedIntercept-v0"
DEV_SEEDS = range(8_100_000, 8_100_008)  # held out: neither training nor test seeds


def _rate(agent: str, schedule: str, seeds=DEV_SEEDS) -> tuple[int, list[dict]]:
    session = Session.build(ENV_ID, "state", agent, ExecutorConfig(schedule=schedule))
    records = [session.run_episode(s)[0] for s in seeds]
    session.close()
    return sum(r["success"] for r in records), records


def _drive(env, goal: np.ndarray, steps: int, gain: float = 0.3) -> dict:
    """Step the TCP target towards ``goal`` (3,) for ``steps`` steps; the last info."""
    info = {}
    for _ in range(steps):
        obs = env.unwrapped._observation()
        a = reach_chunk(obs["tcp_command"][:3], [goal], [gain])[0]
        _, _, _, _, info = env.step(a)
    return info


@pytest.mark.parametrize("schedule", SCHEDULES)
def test_the_expert_taps_on_time_under_every_schedule(schedule):
    wins, records = _rate("oracle", schedule)
    assert wins == len(DEV_SEEDS), records


@pytest.mark.parametrize("schedule", SCHEDULES)
def test_the_reference_with_measured_dt_succeeds_under_every_schedule(schedule):
    wins, records = _rate("intercept-ref", schedule)
    assert wins == len(DEV_SEEDS), records


def test_counting_queries_works_only_when_intervals_are_constant():
    full, _ = _rate("intercept-ref-nodt", "full")
    assert full == len(DEV_SEEDS)
    for schedule in ("adaptive", "jitter"):  # intervals differ between the visible and hidden phase
        wins, records = _rate("intercept-ref-nodt", schedule)
        assert wins <= len(DEV_SEEDS) // 2, (schedule, records)
        assert all(r["failure_tag"] in ("Target", "Stage", None) for r in records)


def test_the_puck_is_unobserved_while_hidden_and_nothing_else_changes():
    env = gym.make(ENV_ID)
    obs, info = env.reset(seed=8_200_000)
    u = env.unwrapped
    assert "velocity" not in " ".join(obs) and obs["objects"][0, 7] == 1.0
    hidden_obs, ys = [], []
    for _ in range(int(round(u.pass_time / u.config.control_dt)) + 5):
        obs, _, _, _, info = env.step(np.array([0, 0, 0, 0, 1.0], dtype=np.float32))
        y = info["object_poses"]["puck"][1]
        assert (obs["objects"][0, 7] == 1.0) == (y + PUCK_RADIUS < COVER_Y0)
        if obs["objects"][0, 7] == 0.0:
            hidden_obs.append({k: obs[k].copy() for k in ("objects", "fixtures")})
            ys.append(y)
    assert len(hidden_obs) > 10 and np.all(np.diff(ys) > 0)  # the puck moves on, unseen
    for o in hidden_obs:
        assert not o["objects"].any()
        np.testing.assert_array_equal(o["fixtures"], hidden_obs[0]["fixtures"])
    # constant speed, as drawn
    speed = np.diff(ys).mean() / u.config.control_dt
    assert abs(speed - info["puck_speed"]) < 1e-6 and InterceptTiming().speed[0] <= speed <= InterceptTiming().speed[1]
    env.close()


def test_while_hidden_nothing_observed_tells_the_speed_or_the_time_since_it_vanished():
    """The hidden fact is when the puck will be under the mark: its speed and the time
    since it vanished. With the arm held still, every observed entry (the robot's too) is
    the same at every hidden step and for the slowest and the fastest puck of one seed, so
    a memoryless reader has nothing to go by; only a belief carried from the visible phase
    (or the arm itself, moved by the policy) can time the tap."""
    env = gym.make(ENV_ID)
    still = np.array([0, 0, 0, 0, 1.0], dtype=np.float32)
    hidden, due = {}, {}
    for speed in InterceptTiming().speed:
        obs, info = env.reset(seed=8_200_001, options={"speed": speed})
        due[speed] = info["pass_time"]
        rows = []
        for _ in range(119):
            obs, _, term, trunc, _ = env.step(still)
            if obs["objects"][0, 7] == 0.0:
                rows.append(np.concatenate([np.ravel(obs[k]).astype(np.float64) for k in sorted(obs)
                                            if k != "instruction"]))
            if term or trunc:
                break
        hidden[speed] = np.stack(rows)
    slow, fast = hidden.values()
    assert min(len(slow), len(fast)) > 10 and abs(due[0.05] - due[0.10]) > 0.5   # due a second apart
    every = np.concatenate([slow, fast])
    np.testing.assert_allclose(every, np.broadcast_to(every[0], every.shape), atol=1e-6)
    env.close()


def test_the_first_contact_is_the_tap_and_off_the_mark_fails():
    env = gym.make(ENV_ID)
    env.reset(seed=8_200_001)
    u = env.unwrapped
    off = u.mark_pos + np.array([0.0, 0.08, 0.0])  # on the roof, away from the mark
    _drive(env, off + [0, 0, 0.04], 25)
    info = _drive(env, off - [0, 0, 0.01], 10, gain=1.0)
    assert info["stage"] == 2 and info["on_mark"] is False and info["failure_tag"] == "Exec"
    _drive(env, u.mark_pos + [0, 0, 0.04], 20)  # a later tap on the mark changes nothing
    info = _drive(env, u.mark_pos - [0, 0, 0.01], 10, gain=1.0)
    assert info["on_mark"] is False and not info["success"]
    env.close()


def test_an_early_tap_on_the_mark_is_a_target_failure():
    env = gym.make(ENV_ID, info="numeric")
    env.reset(seed=8_200_002)
    u = env.unwrapped
    _drive(env, u.mark_pos + [0, 0, 0.04], 20)
    info = _drive(env, u.mark_pos - [0, 0, 0.01], 6, gain=1.0)
    assert info["on_mark"] == 1.0 and info["tap_error"] < -InterceptTiming().window
    assert info["failure_tag"] == 2 and not info["success"]  # Target, in numeric form
    assert info["object_poses"].shape == (1, 7) and info["events"].dtype == bool
    env.close()


def test_references_refuse_other_tasks_and_replay_a_seed():
    ctx = AgentContext("TFP/ObjectSwap-v1", "state", 10, (-1.0,) * 5, (1.0,) * 5, 0.05)
    with pytest.raises(ValueError, match="reference for TFP/OccludedIntercept-v0 only, got env 'TFP/ObjectSwap-v1'"):
        make_agent("intercept-ref", ctx)
    bad = AgentContext(ENV_ID, "state", 10, (-1.0,) * 5, (1.0,) * 5, 0.05, {"tap_probability": 2})
    with pytest.raises(ValueError, match=r"tap_probability must be a number in \[0, 1\], got 2"):
        make_agent("intercept-memoryless", bad)
    seeds = [8_300_000, 8_300_000]
    _, records = _rate("intercept-memoryless", "random", seeds)
    assert records[0] == records[1]


def test_its_demos_are_collected_under_every_schedule_in_turn(tmp_path):
    from tfp_bench.training.dataset import collect, load_dataset
    from tfp_bench.envs import task_spec
    from tfp_bench.harness.executor import demo_schedules

    assert task_spec(ENV_ID).demo_schedule == "mixed"
    meta = collect(ENV_ID, 4, tmp_path / "demos", executor=ExecutorConfig(),
                   schedules=demo_schedules(task_spec(ENV_ID).demo_schedule))
    assert meta["schedules"] == ["full", "adaptive", "random", "jitter"] and meta["expert_success"] == 4
    data, _ = load_dataset(tmp_path / "demos")
    ep, dt, init = data.get("episode").numpy(), data.get("dt").numpy().reshape(-1), data.get("is_init").numpy().reshape(-1)
    full, rand = dt[(ep == 0) & ~init], dt[(ep == 2) & ~init]
    assert np.allclose(full, 0.5) and rand.std() > 0.05  # episode 0 under full, episode 2 under random
    with pytest.raises(ValueError, match="unknown demo schedule 'sometimes'; valid: full, adaptive, random, jitter, mixed"):
        demo_schedules("sometimes")


def test_the_speed_option_forces_the_speed_and_keeps_the_other_draws():
    env = gym.make(ENV_ID)
    _, free = env.reset(seed=8_400_000)
    mark = env.unwrapped.mark_pos.copy()
    _, forced = env.reset(seed=8_400_000, options={"speed": 0.09})
    assert forced["puck_speed"] == 0.09 and free["puck_speed"] != 0.09
    np.testing.assert_array_equal(env.unwrapped.mark_pos, mark)
    for bad in (0.2, True, "0.07"):
        with pytest.raises(ValueError, match=r"option speed must be a number of m/s in \[0.05, 0.1\], got "):
            env.reset(seed=0, options={"speed": bad})
    env.close()
