"""The evaluation protocol's seed lists: training and test seeds never overlap.

Demonstrations are collected from ``train_seeds``; every evaluation uses
``test_seeds`` in order. Seeds are integers passed to ``env.reset(seed=...)``.
"""

from __future__ import annotations

TRAIN_SEED_START = 0
TEST_SEED_START = 1_000_000  # far above any training seed count we will ever collect
MAX_TRAIN_SEEDS = TEST_SEED_START - TRAIN_SEED_START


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
