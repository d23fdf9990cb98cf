"""Spaces shared by every tfp-bench env: the instruction text space and validation of a
single action against a 1-D Box."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

INSTRUCTION_CHARSET: str = "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789 ,.'-"
INSTRUCTION_MAX_LEN: int = 96


def instruction_space() -> spaces.Text:
    """The ``instruction`` entry of every observation: a natural-language task string."""
    return spaces.Text(max_length=INSTRUCTION_MAX_LEN, min_length=1, charset=INSTRUCTION_CHARSET)


def validate_box_action(action: Any, space: spaces.Box) -> np.ndarray:
    """``action`` as float64 of ``space.shape``, clipped to the bounds, or a ValueError that
    names the expected shape and bounds and what came instead."""
    shape = space.shape
    try:
        arr = np.asarray(action)
    except Exception as exc:  # ragged lists, objects that are not array-like
        raise ValueError(f"action must be array-like of shape {shape} in {space}, "
                         f"got {type(action).__name__}") from exc
    if arr.dtype.kind not in "fiu":
        raise ValueError(f"action must be a real-valued (float or int) array of shape {shape} in "
                         f"{space}, got dtype {arr.dtype}")
    if arr.shape != shape:
        raise ValueError(f"action must have shape {shape} in {space}, got shape {arr.shape}")
    arr = arr.astype(np.float64)
    if not np.isfinite(arr).all():
        raise ValueError(f"action contains NaN or inf at indices {np.flatnonzero(~np.isfinite(arr)).tolist()}; "
                         f"expected finite values in {space}")
    return np.clip(arr, space.low, space.high)
