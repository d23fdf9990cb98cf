"""The evaluation protocol: seed lists (training and test seeds never overlap) and the
random streams derived from an episode seed.

Demonstrations are collected from ``train_seeds``; every evaluation uses
``test_seeds`` in order. Seeds are integers passed to ``env.reset(seed=...)``.

Every source of randomness in an episode other than the env's own (which Gymnasium
seeds from ``reset(seed=...)``) draws from its own stream of the episode seed,
``SeedSequence([seed, STREAM])``, so that none of them shifts another: the scripted
expert's speed and pause variation, the executor's ``random``/``jitter`` prefixes, the
random agent's actions and a learned agent's flow-sampling noise.
"""

from __future__ import annotations

import numpy as np

TRAIN_SEED_START = 0
TEST_SEED_START = 1_000_000  # far above any training seed count we will ever collect
MAX_TRAIN_SEEDS = TEST_SEED_START - TRAIN_SEED_START

EXPERT_STREAM = 7      # scripted experts (``tfp_bench.envs.expert_rng``)
EXECUTOR_STREAM = 11   # the executor's random and jitter schedules
RANDOM_AGENT_STREAM = 13  # the seeded random agent
SAMPLE_STREAM = 17     # a learned agent's flow-sampling noise
PERTURB_STREAM = 23    # the perturbation layer (``tfp_bench.envs.perturbation``): its parameters and per-frame noise


def train_seeds(n: int) -> list[int]:
    """The first ``n`` training seeds."""
    if not 0 < n <= MAX_TRAIN_SEEDS:
        raise ValueError(f"number of training seeds must be in [1, {MAX_TRAIN_SEEDS}], got {n}")
    return list(range(TRAIN_SEED_START, TRAIN_SEED_START + n))


def test_seeds(n: int) -> list[int]:
    """The first ``n`` test seeds."""
    if n < 1:
        raise ValueError(f"number of test seeds must be >= 1, got {n}")
    return list(range(TEST_SEED_START, TEST_SEED_START + n))


def stream(seed: int, stream_id: int) -> np.random.SeedSequence:
    """The seed sequence of one random stream of an episode seed.

    Example:
        >>> draw = lambda ss: np.random.default_rng(ss).integers(1000, size=3).tolist()
        >>> draw(stream(5, EXPERT_STREAM)) == draw(stream(5, EXPERT_STREAM))
        True
        >>> draw(stream(5, EXPERT_STREAM)) == draw(stream(5, SAMPLE_STREAM))
        False
    """
    return np.random.SeedSequence([int(seed), int(stream_id)])
