"""Checks of the ``reset`` arguments shared by every tfp-bench env, so that each env
refuses the same bad input with the same message.

Seeds: ``None`` or an integer (``int`` or a NumPy integer, never ``bool``) in
``[0, 2**32)``. Gymnasium alone takes any non-negative Python ``int`` and ManiSkill only
seeds below ``2**32``; one rule for every env keeps a seed list valid for all of them
(the protocol's test seeds start at 1,000,000, far inside the range).

Options: ``None`` or a mapping of option name to value; each env checks the names and
values it accepts.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

SEED_END: int = 2**32  # seeds are in [0, SEED_END)


def is_int(value: Any) -> bool:
    """Whether ``value`` is an integer (``int`` or a NumPy integer), not a ``bool``."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


def check_seed(seed: Any) -> int | None:
    """``seed`` as a Python ``int`` (or None), or a ValueError saying what a seed must be.

    Example:
        >>> check_seed(np.int64(7)), check_seed(None)
        (7, None)
        >>> check_seed(2**32)
        Traceback (most recent call last):
            ...
        ValueError: seed must be None or an integer in [0, 2**32), got 4294967296
    """
    if seed is None:
        return None
    if not is_int(seed) or not 0 <= seed < SEED_END:
        raise ValueError(f"seed must be None or an integer in [0, 2**32), got {seed!r}")
    return int(seed)


def check_options(options: Any, env_name: str, valid: tuple[str, ...]) -> dict[str, Any]:
    """``options`` as a new dict (``{}`` for None), or a ValueError when it is not a
    mapping or names an option that ``env_name`` does not accept."""
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise ValueError(f"reset options must be a dict (option name -> value) or None, "
                         f"got {type(options).__name__} {options!r}")
    unknown = sorted(set(options) - set(valid), key=str)
    if unknown:
        raise ValueError(f"unknown reset option(s) {unknown} for {env_name}; valid options: "
                         f"{', '.join(valid) or '(none)'}")
    return dict(options)
