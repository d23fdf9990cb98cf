"""Properties of the shared irregular-query executor."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import tfp_bench  # noqa: F401
from tfp_bench.harness.executor import (SCHEDULES, ChunkExecutor, ExecutorConfig, adaptive_prefix, choose_prefix,
                                risk_profile, schedule_stats)

H = 10


def smooth_chunk(h: int = H, grip: float = 0.0) -> np.ndarray:
    base = np.array([0.0, 1.5, -1.4, -1.57, 1.47, 0.0, grip])
    ramp = np.linspace(0, 0.05, h)[:, None] * np.array([1, 1, 1, 0, 0, 0, 0])
    return base + ramp


chunks = st.integers(1, 12).flatmap(lambda h: st.tuples(
    st.just(h),
    st.lists(st.lists(st.floats(-3, 3, allow_nan=False), min_size=7, max_size=7), min_size=h, max_size=h)))


@given(chunks, st.sampled_from(SCHEDULES), st.data())
@settings(max_examples=200, deadline=None)
def test_prefix_within_bounds(hc, schedule, data):
    h, rows = hc
    e_min = data.draw(st.integers(1, h))
    cfg = ExecutorConfig(schedule=schedule, horizon=h, e_min=e_min)
    chunk = np.array(rows)
    prev = None if data.draw(st.booleans()) else np.array(data.draw(st.lists(st.floats(-3, 3), min_size=7, max_size=7)))
    e = choose_prefix(chunk, prev, cfg, np.random.default_rng(data.draw(st.integers(0, 2**31))))
    assert e_min <= e <= h
    if schedule == "full":
        assert e == h


def test_adaptive_runs_full_horizon_on_smooth_chunks():
    cfg = ExecutorConfig(schedule="adaptive")
    c = smooth_chunk()
    assert adaptive_prefix(c, c[0], cfg) == H


@pytest.mark.parametrize("j", [3, 4, 6, 9])
def test_adaptive_cuts_at_a_gripper_transition(j):
    cfg = ExecutorConfig(schedule="adaptive", e_min=3)
    c = smooth_chunk()
    c[j:, 6] = 1.0  # gripper closes at step j
    risk, boundary = risk_profile(c, c[0], cfg)
    assert np.flatnonzero(boundary).tolist() == [j]
    assert adaptive_prefix(c, c[0], cfg) == j + 1


def test_adaptive_transition_before_e_min_is_clipped():
    cfg = ExecutorConfig(schedule="adaptive", e_min=3)
    c = smooth_chunk()
    c[1:, 6] = 1.0
    assert adaptive_prefix(c, c[0], cfg) == 3


def test_adaptive_stops_before_sustained_high_risk():
    cfg = ExecutorConfig(schedule="adaptive", e_min=2, sustain=2, risk_threshold=0.05)
    c = smooth_chunk()
    c[6::2, 0] += 0.5  # oscillation from step 6: large jerk from there on
    e = adaptive_prefix(c, c[0], cfg)
    risk, _ = risk_profile(c, c[0], cfg)
    first = next(i for i in range(H - 1) if risk[i] > 0.05 and risk[i + 1] > 0.05)
    assert e == first and e < H


def test_continuity_term_counts_the_jump_from_the_previous_action():
    cfg = ExecutorConfig(continuity_weight=2.0, jerk_weight=0.0, boundary_weight=0.0)
    c = smooth_chunk()
    prev = c[0].copy()
    prev[2] += 0.3
    risk, _ = risk_profile(c, prev, cfg)
    assert risk[0] == pytest.approx(0.6) and np.all(risk[1:] == 0)


def test_random_and_jitter_are_seeded():
    c = smooth_chunk()
    for schedule in ("random", "jitter"):
        cfg = ExecutorConfig(schedule=schedule)
        a = [choose_prefix(c, None, cfg, np.random.default_rng(3)) for _ in range(5)]
        b = [choose_prefix(c, None, cfg, np.random.default_rng(3)) for _ in range(5)]
        assert a == b
    rng = np.random.default_rng(0)
    draws = {choose_prefix(c, None, ExecutorConfig(schedule="random"), rng) for _ in range(200)}
    assert draws == set(range(3, 11))


def test_schedule_stats():
    s = schedule_stats([0.5, 0.5, 0.25, 0.25])
    assert s["queries"] == 4 and s["dt_mean"] == pytest.approx(0.375)
    assert s["dt_cv"] == pytest.approx(0.125 / 0.375)
    assert schedule_stats([0.5] * 3)["dt_cv"] == 0.0


@pytest.mark.parametrize("kw,match", [
    ({"schedule": "sometimes"}, r"unknown schedule 'sometimes'; valid schedules: full, adaptive, random, jitter"),
    ({"horizon": 0}, r"horizon must be >= 1"), ({"e_min": 11}, r"e_min must be in \[1, horizon=10\]"),
    ({"risk_threshold": -1}, r"risk_threshold must be >= 0")])
def test_config_errors(kw, match):
    with pytest.raises(ValueError, match=match):
        ExecutorConfig(**kw)


# ------------------------------------------------------------ with the real env
def _make(schedule: str, horizon: int, e_min: int, max_steps: int = 37) -> ChunkExecutor:
    return ChunkExecutor(gym.make("TFP/ObjectSwap-v0", max_episode_steps=max_steps),
                         ExecutorConfig(schedule=schedule, horizon=horizon, e_min=e_min))


@given(st.sampled_from(SCHEDULES), st.integers(1, 8), st.integers(0, 1000), st.data())
@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_executed_steps_sum_to_episode_length(schedule, horizon, seed, data):
    e_min = data.draw(st.integers(1, horizon))
    env = _make(schedule, horizon, e_min)
    obs, _ = env.reset(seed=seed)
    assert obs["dt"][0] == pytest.approx(horizon * 0.05)
    rng = np.random.default_rng(seed)
    home = np.concatenate([env.unwrapped.home_qpos, [0.0]])
    total, done = 0, False
    while not done:
        chunk = home + rng.normal(0, 0.02, size=(horizon, 7))
        chunk[:, 6] = rng.integers(0, 2, size=horizon)
        obs, _, term, trunc, info = env.step(chunk)
        assert 1 <= info["executed"] <= info["planned"] <= horizon
        assert obs["dt"][0] == pytest.approx(info["executed"] * 0.05)
        np.testing.assert_array_equal(info["executed_actions"], chunk[: info["executed"]].astype(np.float32))  # as run
        total += int(info["executed"])
        done = term or trunc
    assert total == 37 == info["elapsed_steps"]
    assert sum(e for e, _ in env.episode_schedule) == 37
    env.close()


def test_full_with_h1_equals_plain_stepping():
    plain = gym.make("TFP/ObjectSwap-v0", max_episode_steps=30)
    chunked = _make("full", 1, 1, max_steps=30)
    o1, _ = plain.reset(seed=9)
    o2, _ = chunked.reset(seed=9)
    rng = np.random.default_rng(1)
    home = np.concatenate([plain.unwrapped.home_qpos, [0.0]])
    for _ in range(30):
        a = home + rng.normal(0, 0.05, size=7)
        o1, r1, t1, u1, _ = plain.step(a)
        o2, r2, t2, u2, _ = chunked.step(a[None])
        for k in o1:
            if k != "instruction":
                np.testing.assert_array_equal(o1[k], o2[k])
        assert (r1, t1, u1) == (r2, t2, u2)
    assert u1


def test_episode_end_inside_a_prefix_stops_it():
    env = _make("full", 10, 10, max_steps=15)
    env.reset(seed=0)
    home = np.tile(np.concatenate([env.unwrapped.home_qpos, [0.0]]), (10, 1))
    _, _, _, trunc, info = env.step(home)
    assert info["executed"] == 10 and not trunc
    _, _, _, trunc, info = env.step(home)
    assert info["executed"] == 5 and info["planned"] == 10 and trunc


@pytest.mark.parametrize("bad,match", [
    (np.zeros((9, 7)), r"shape \(H, Da\) = \(10, 7\), got \(9, 7\)"),
    (np.full((10, 7), np.nan), r"NaN or inf in rows \[0, 1"),
    (np.array([["x"] * 7] * 10), r"real-valued")])
def test_bad_chunks(bad, match):
    env = _make("full", 10, 3)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.step(bad)
