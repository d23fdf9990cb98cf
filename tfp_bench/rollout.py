"""Run scripted experts for whole episodes (the first main job, before agents land)."""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import numpy as np

from tfp_bench.envs import check_env_id, make_expert

EXPERT_STREAM = 7  # keeps the expert's random stream apart from the env's


@dataclass(frozen=True)
class EpisodeOutcome:
    """One episode's result."""

    seed: int
    success: bool
    steps: int
    failure_tag: str | None


def expert_rng(seed: int) -> np.random.Generator:
    """The expert's generator for an episode seed (independent of the env's stream)."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), EXPERT_STREAM]))


def run_expert_episode(env: gym.Env, env_id: str, seed: int) -> EpisodeOutcome:
    """Reset ``env`` with ``seed`` and run its scripted expert until the episode ends."""
    check_env_id(env_id)
    env.reset(seed=seed)
    expert = make_expert(env_id, expert_rng(seed))
    expert.reset(env)
    steps = 0
    while True:
        _, _, terminated, truncated, info = env.step(expert.act(env))
        steps += 1
        if terminated or truncated:
            return EpisodeOutcome(seed, bool(info["success"]), steps, info["failure_tag"])
