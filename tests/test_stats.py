"""The statistics reproduce the intervals printed in the paper."""

from __future__ import annotations

import pytest

from tfp_bench.core.stats import difference_interval, wilson_interval


@pytest.mark.parametrize("s,n,low,high", [
    (494, 500, 97.4, 99.4), (498, 500, 98.6, 99.9), (462, 500, 89.7, 94.4),
    (3, 20, 5.2, 36.0), (15, 20, 53.1, 88.8), (8, 20, 21.9, 61.3), (18, 20, 69.9, 97.2)])
def test_wilson_matches_paper(s, n, low, high):
    est, lo, hi = wilson_interval(s, n).as_percent()
    assert (lo, hi) == (low, high)
    assert est == pytest.approx(100 * s / n, abs=0.05)


def test_difference_matches_paper():
    assert difference_interval(485, 500, 462, 500).as_percent() == (4.6, 1.8, 7.4)


def test_wilson_edges_stay_in_unit_interval():
    assert wilson_interval(0, 10).low == 0.0
    assert wilson_interval(10, 10).high == 1.0


@pytest.mark.parametrize("s,n", [(-1, 10), (11, 10), (1, 0), (1.5, 10)])
def test_bad_counts(s, n):
    with pytest.raises(ValueError, match="successes"):
        wilson_interval(s, n)
