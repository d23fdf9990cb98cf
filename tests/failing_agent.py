"""A plugin agent that raises mid-episode on one seed, for the evaluation-failure tests:
``--agent tests.failing_agent:FailOnSeed``."""

from __future__ import annotations

import os

from tfp_bench.agents.scripted import RandomAgent
from tfp_bench.core.seeds import EpisodeRng, test_seeds

#: names the seed to fail on (``none``: fail on none); default: the 5th test seed
FAIL_SEED_ENV = "TFP_TEST_FAIL_SEED"
#: when set, the path of a file each episode's seed is appended to as it starts
SEED_LOG_ENV = "TFP_TEST_SEED_LOG"


def fail_seed() -> int | None:
    """The seed FailOnSeed raises on, from the environment (read when an episode starts)."""
    value = os.environ.get(FAIL_SEED_ENV, str(test_seeds(5)[4]))
    return None if value == "none" else int(value)


_SEED_OF: dict[int, int] = {}


def published_seed(rng: EpisodeRng) -> int | None:
    """The published test seed (of the first 1000) whose agent streams ``rng`` holds, else
    None: what anyone can tabulate from the public seed list (agents are not told seeds)."""
    if not _SEED_OF:
        _SEED_OF.update({EpisodeRng.of_episode(s).seed32(): s for s in test_seeds(1000)})
    return _SEED_OF.get(rng.seed32())


class FailOnSeed(RandomAgent):
    """The random agent, except that on the third query of seed :func:`fail_seed` it
    raises RuntimeError. ``config()`` is the random agent's, so a run folder of it
    resumes whatever seed it fails on."""

    name = "fail-on-seed"

    def reset(self, rng: EpisodeRng) -> None:
        super().reset(rng)
        # agents are not told the seed: recognise the test seeds' streams, as a test may
        self.seed, self.queries = published_seed(rng), 0
        if os.environ.get(SEED_LOG_ENV):
            with open(os.environ[SEED_LOG_ENV], "a") as f:  # appends of one short line do not interleave
                f.write(f"{self.seed}\n")

    def act(self, obs, dt, instruction):
        self.queries += 1
        if self.queries == 3 and self.seed == fail_seed():
            raise RuntimeError(f"FailOnSeed fails on seed {self.seed}")
        return super().act(obs, dt, instruction)
