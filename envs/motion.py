"""Motion timing shared by the scripted experts."""

from __future__ import annotations

import numpy as np


def min_jerk(n: int) -> np.ndarray:
    """(n,) minimum-jerk phase from just above 0 to exactly 1."""
    s = np.arange(1, n + 1) / n
    return 10 * s**3 - 15 * s**4 + 6 * s**5
