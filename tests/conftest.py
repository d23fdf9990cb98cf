"""Shared fixtures: expert rollouts are expensive, so each env's are run once."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import tfp_bench  # noqa: F401
from tfp_bench.envs import expert_rng, make_expert

EXPERT_SEEDS = list(range(100))  # the "100 fixed seeds"


def rollout_expert(env_id: str, seed: int, obs_mode: str = "state"):
    """(first obs, last obs, last info) of one expert episode; ``info["first_success_step"]``
    is added: the first step from which success held to the end (None if it never did)."""
    env = gym.make(env_id, obs_mode=obs_mode)
    first, _ = env.reset(seed=seed)
    expert = make_expert(env_id, expert_rng(seed))
    expert.reset(env)
    since = None
    while True:
        obs, _, term, trunc, info = env.step(expert.act(env))
        since = (since if since is not None else info["elapsed_steps"]) if info["success"] else None
        if term or trunc:
            env.close()
            info["first_success_step"] = since
            return first, obs, info


@pytest.fixture(scope="session")
def expert_runs():
    cache: dict[str, list] = {}

    def get(env_id: str):
        if env_id not in cache:
            cache[env_id] = [rollout_expert(env_id, s) for s in EXPERT_SEEDS]
        return cache[env_id]

    return get


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(0)
