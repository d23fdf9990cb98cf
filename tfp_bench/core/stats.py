"""Binomial statistics for success rates, as the paper reports them.

Wilson score interval for one success rate; Wald interval for the difference of two
independent proportions (the paper's "+4.6 pp [+1.8, +7.4]" for 485/500 vs 462/500); and,
for two agents run on the same seeds, the paired (discordant-pair) view: the exact
McNemar test and the Wald interval of the paired difference.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

Z95 = 1.959963984540054


@dataclass(frozen=True)
class Interval:
    """A point estimate with a two-sided interval, all as proportions in [0, 1]
    (or [-1, 1] for differences)."""

    estimate: float
    low: float
    high: float

    def as_percent(self, digits: int = 1) -> tuple[float, float, float]:
        return tuple(round(100 * v, digits) for v in (self.estimate, self.low, self.high))


def _check_counts(successes: int, trials: int, name: str = "") -> None:
    if isinstance(successes, bool) or isinstance(trials, bool) or int(successes) != successes or int(trials) != trials:
        raise ValueError(f"{name}successes and trials must be integers, got {successes!r}, {trials!r}")
    if trials < 1 or not 0 <= successes <= trials:
        raise ValueError(f"{name}need 0 <= successes <= trials and trials >= 1, got {successes}/{trials}")


def wilson_interval(successes: int, trials: int, z: float = Z95) -> Interval:
    """Wilson score interval of a binomial proportion.

    >>> wilson_interval(3, 20).as_percent()
    (15.0, 5.2, 36.0)
    """
    _check_counts(successes, trials)
    p = successes / trials
    denom = 1 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denom
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denom
    low = 0.0 if successes == 0 else max(0.0, centre - half)  # exact at the edges, not round-off
    high = 1.0 if successes == trials else min(1.0, centre + half)
    return Interval(p, low, high)


def difference_interval(s1: int, n1: int, s2: int, n2: int, z: float = Z95) -> Interval:
    """Wald interval of p1 - p2 for two independent binomial samples.

    >>> difference_interval(485, 500, 462, 500).as_percent()
    (4.6, 1.8, 7.4)
    """
    _check_counts(s1, n1, "first: ")
    _check_counts(s2, n2, "second: ")
    p1, p2 = s1 / n1, s2 / n2
    se = math.sqrt(p1 * (1 - p1) / n1 + p2 * (1 - p2) / n2)
    d = p1 - p2
    return Interval(d, d - z * se, d + z * se)


def mcnemar_exact(b: int, c: int) -> float:
    """Two-sided exact McNemar p-value from the discordant pairs of a paired comparison:
    ``b`` seeds only the first agent solved, ``c`` only the second (a binomial test of b
    out of b + c at 1/2).

    >>> round(mcnemar_exact(10, 2), 4)
    0.0386
    """
    for v, name in ((b, "b"), (c, "c")):
        if isinstance(v, bool) or int(v) != v or v < 0:
            raise ValueError(f"{name} must be a non-negative integer count of discordant seeds, got {v!r}")
    n = int(b) + int(c)
    if n == 0:
        return 1.0
    tail = sum(math.comb(n, i) for i in range(min(b, c) + 1)) / 2 ** n
    return min(1.0, 2 * tail)


def paired_difference_interval(b: int, c: int, n: int, z: float = Z95) -> Interval:
    """Wald interval of p1 - p2 for two agents on the same ``n`` seeds, from the discordant
    counts (``b`` only the first succeeded, ``c`` only the second).

    >>> paired_difference_interval(10, 2, 100).as_percent()
    (8.0, 1.4, 14.6)
    """
    if isinstance(n, bool) or int(n) != n or n < 1 or not (0 <= b and 0 <= c and b + c <= n):
        raise ValueError(f"need n >= 1 seeds and 0 <= b, c with b + c <= n, got b={b}, c={c}, n={n}")
    d = (b - c) / n
    se = math.sqrt(max(b + c - (b - c) ** 2 / n, 0.0)) / n
    return Interval(d, d - z * se, d + z * se)


def fisher_exact(s1: int, n1: int, s2: int, n2: int) -> float:
    """Two-sided p-value of Fisher's exact test that two binomial samples share one success
    rate (the tables as or less likely than the observed one, given the margins).

    >>> round(fisher_exact(100, 100, 0, 20), 12) == 0.0, round(fisher_exact(50, 100, 10, 20), 3)
    (True, 1.0)
    """
    _check_counts(s1, n1, "first: ")
    _check_counts(s2, n2, "second: ")
    k, n = s1 + s2, n1 + n2
    lo, hi = max(0, k - n2), min(k, n1)
    total = math.comb(n, k)
    probs = {x: math.comb(n1, x) * math.comb(n2, k - x) / total for x in range(lo, hi + 1)}
    observed = probs[s1]
    return min(1.0, sum(p for p in probs.values() if p <= observed * (1 + 1e-7)))
