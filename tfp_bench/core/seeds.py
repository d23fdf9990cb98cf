"""The evaluation protocol: seed lists (training and test seeds never overlap) and the
random streams derived from an episode seed.

Demonstrations are collected from ``train_seeds``; every evaluation uses
``test_seeds`` in order. Seeds are integers passed to ``env.reset(seed=...)``.

Every source of randomness in an episode other than the env's own (which Gymnasium
seeds from ``reset(seed=...)``) draws from its own stream of the episode seed,
``SeedSequence([seed, STREAM])``, so that none of them shifts another: the scripted
expert's speed and pause variation, the executor's ``random``/``jitter`` prefixes, the
random agent's actions and a learned agent's flow-sampling noise.

Agents never see the seed: ``Agent.reset`` gets an :class:`EpisodeRng`, the episode's
agent streams as hashed state (what they draw is what ``stream(seed, id)`` gives).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

TRAIN_SEED_START = 0
TEST_SEED_START = 1_000_000  # far above any training seed count we will ever collect
MAX_TRAIN_SEEDS = TEST_SEED_START - TRAIN_SEED_START
#: the most test episodes one evaluation (and one results file) may have
MAX_TEST_EPISODES = 10_000

EXPERT_STREAM = 7      # scripted experts (``tfp_bench.envs.expert_rng``)
EXECUTOR_STREAM = 11   # the executor's random and jitter schedules
RANDOM_AGENT_STREAM = 13  # the seeded random agent
SAMPLE_STREAM = 17     # a learned agent's flow-sampling noise
PERTURB_STREAM = 23    # the perturbation layer (``tfp_bench.envs.perturbation``): its parameters and per-frame noise
DEMO_NOISE_STREAM = 31  # the noise injected into a demonstrating expert's executed actions (DART)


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


AGENT_STREAM = 29      # a third-party agent's own randomness (``EpisodeRng.generator()``)
#: the streams an agent may draw from (the expert's only for privileged agents)
AGENT_STREAMS = (RANDOM_AGENT_STREAM, SAMPLE_STREAM, AGENT_STREAM)
_WORDS = 4   # 64-bit words of state per stream (what numpy's PCG64 takes from a seed sequence)


class _Words(np.random.bit_generator.ISeedSequence):
    """A seed sequence that gives back stored words (numpy's ``SeedSequence`` keeps its
    entropy, i.e. the episode seed, where an agent could read it)."""

    def __init__(self, words: np.ndarray) -> None:
        self._words = np.asarray(words, dtype=np.uint64)

    def generate_state(self, n_words: int, dtype=np.uint32) -> np.ndarray:
        out = self._words.view(np.uint32) if np.dtype(dtype) == np.uint32 else self._words
        if n_words > out.size:
            raise ValueError(f"a stored stream holds {out.size} words of {np.dtype(dtype)}, {n_words} were asked for")
        return out[:n_words].copy()


class EpisodeRng:
    """An episode's random streams as an agent receives them at ``Agent.reset``: generators
    of the episode seed's streams, never the seed. Built by the harness
    (:meth:`of_episode`); over the wire, :meth:`to_wire` / :meth:`from_wire`.

    Each stream's draws equal ``np.random.default_rng(stream(seed, stream_id))``'s (so a
    results file does not change with the interface), but the object holds only 256 bits
    of hashed state per stream. With ``salt`` (fresh-seed verification draws one) the
    streams are unrelated to any published seed's.

    Example:
        >>> a = EpisodeRng.of_episode(5)
        >>> a.generator(SAMPLE_STREAM).integers(1000, size=3).tolist() == \\
        ...     np.random.default_rng(stream(5, SAMPLE_STREAM)).integers(1000, size=3).tolist()
        True
        >>> EpisodeRng.from_wire(a.to_wire()).seed32(SAMPLE_STREAM) == a.seed32(SAMPLE_STREAM)
        True
    """

    __slots__ = ("_words",)

    def __init__(self, words: Mapping[int, np.ndarray]) -> None:
        self._words = {int(k): np.asarray(v, dtype=np.uint64) for k, v in words.items()}

    @classmethod
    def of_episode(cls, seed: int, *, salt: int = 0, privileged: bool = False) -> "EpisodeRng":
        ids = AGENT_STREAMS + ((EXPERT_STREAM,) if privileged else ())
        def seq(i: int) -> np.random.SeedSequence:
            return stream(seed, i) if not salt else np.random.SeedSequence([int(seed), int(i), int(salt)])
        return cls({i: seq(i).generate_state(_WORDS, np.uint64) for i in ids})

    def _stream(self, stream_id: int) -> _Words:
        if stream_id not in self._words:
            raise ValueError(f"stream {stream_id} is not an agent's; streams given: {sorted(self._words)}")
        return _Words(self._words[stream_id])

    def generator(self, stream_id: int = AGENT_STREAM) -> np.random.Generator:
        """A fresh generator of one stream (``AGENT_STREAM`` for an agent's own use)."""
        return np.random.Generator(np.random.PCG64(self._stream(stream_id)))

    def seed32(self, stream_id: int = AGENT_STREAM) -> int:
        """One 32-bit integer of a stream (``stream(seed, id).generate_state(1)[0]``), to seed
        another library's generator (e.g. ``torch.Generator().manual_seed``)."""
        return int(self._stream(stream_id).generate_state(1)[0])

    def to_wire(self) -> dict[str, list[int]]:
        """The non-privileged streams as a map of stream id to words (JSON / msgpack)."""
        return {str(k): [int(w) for w in v] for k, v in self._words.items() if k in AGENT_STREAMS}

    @classmethod
    def from_wire(cls, data: Any) -> "EpisodeRng":
        """The inverse of :meth:`to_wire` (ValueError naming what is malformed)."""
        if not isinstance(data, Mapping) or not data:
            raise ValueError(f"an episode's streams must be a non-empty map of stream id to {_WORDS} words, got {data!r:.80}")
        words = {}
        for k, v in data.items():
            if not (isinstance(k, str) and k.isdigit() and int(k) in AGENT_STREAMS):
                raise ValueError(f"unknown stream {k!r:.20}; agent streams are {', '.join(map(str, AGENT_STREAMS))}")
            if not (isinstance(v, (list, tuple)) and len(v) == _WORDS
                    and all(isinstance(w, int) and not isinstance(w, bool) and 0 <= w < 2**64 for w in v)):
                raise ValueError(f"stream {k} must be {_WORDS} integers in [0, 2**64), got {v!r:.80}")
            words[int(k)] = np.asarray(v, dtype=np.uint64)
        return cls(words)

    def __repr__(self) -> str:
        return f"EpisodeRng(streams={sorted(self._words)})"


FRESH_SEED_START = 2**31  # verification's unpublished seeds lie in [2**31, 2**32)


def fresh_seeds(n: int, rng: np.random.Generator) -> list[int]:
    """``n`` distinct seeds no protocol publishes (never training or test seeds), drawn by
    ``rng`` (verification passes one seeded from OS entropy, so nobody knows them before).

    Example:
        >>> s = fresh_seeds(3, np.random.default_rng(0))
        >>> len(set(s)) == 3 and all(FRESH_SEED_START <= x < 2**32 for x in s)
        True
    """
    if not 0 < n <= 100_000:
        raise ValueError(f"number of fresh seeds must be in [1, 100000], got {n}")
    out: list[int] = []
    while len(out) < n:
        for x in rng.integers(FRESH_SEED_START, 2**32, size=n - len(out)).tolist():
            if x not in out:
                out.append(int(x))
    return out
