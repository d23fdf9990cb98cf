"""Nothing to read but memory: a memoryless reader cannot tell a task's start states from
its end states (``tfp_bench.analysis.tells``: a threshold on one feature, a logistic
regression on a pair with its difference, and two readers of the whole state vector, each
scored on episodes it was not chosen on).

On the expert's episodes of ``conftest.expert_runs`` (held-out seeds, shared with the
expert tests): the readers must catch the v1 tasks' known tell (the tracking residual
``tcp_command - tcp_pose`` that joint friction leaves after any motion), so the suite can
fail.
"""

from __future__ import annotations

import numpy as np
import pytest

from tfp_bench.analysis.tells import find_tells, state_vector

pytestmark = pytest.mark.mujoco

CHANCE_BOUND = 0.60


def _start_end(episodes) -> tuple[np.ndarray, np.ndarray, list[str]]:
    starts = [state_vector(first) for first, _, _ in episodes]
    ends = [state_vector(last) for _, last, info in episodes if info["success"]]
    return np.stack([v for v, _ in starts]), np.stack([v for v, _ in ends]), starts[0][1]


def test_the_readers_are_at_chance_on_one_distribution_and_find_a_residual():
    rng = np.random.default_rng(3)
    names = [f"f{i}" for i in range(12)]
    same = find_tells(rng.normal(size=(100, 12)), rng.normal(size=(100, 12)), names)
    assert same.best[1] <= CHANCE_BOUND, same.describe()
    start, end = rng.normal(size=(100, 12)), rng.normal(size=(100, 12))
    start[:, 7] = start[:, 4] + rng.normal(0, 1e-5, 100)          # command = pose at the start
    end[:, 7] = end[:, 4] - 4e-4 + rng.normal(0, 1e-5, 100)       # a static error at the end
    leak = find_tells(start, end, names)
    assert leak.accuracy["pair"] > 0.95 and leak.found["pair"] == "f4 - f7", leak.describe()
    shifted = end.copy()
    shifted[:, 2] += 1.5
    assert find_tells(start, shifted, names).accuracy["single"] > 0.7


@pytest.mark.slow
def test_the_readers_catch_the_v1_tracking_residual(expert_runs):
    """ObjectSwap-v1 stays registered for its entries and is documented as leaking: "not
    started" and "done" differ by joint friction's tracking residual (CountingPickPlace-v1
    leaks the same way; its expert episodes would cost this suite 6 CPU-minutes more)."""
    start, end, names = _start_end(expert_runs("TFP/ObjectSwap-v1"))
    report = find_tells(start, end, names)
    assert report.accuracy["pair"] > 0.9 and "tcp_command" in report.found["pair"], report.describe()
