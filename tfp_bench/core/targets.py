"""Loading what a ``package.module:Attr`` target names (agents, memories, plug-ins)."""

from __future__ import annotations

import importlib
from typing import Any


def load_target(target: str, what: str = "agent") -> Any:
    """What a ``package.module:Attr`` target names (``what``: the word its errors use);
    ValueError when it cannot be imported or found."""
    module, _, attr = target.partition(":")
    if not module or not attr:
        raise ValueError(f"{what} target must look like 'package.module:Class', got {target!r}")
    try:
        obj = importlib.import_module(module)
    except ImportError as exc:
        raise ValueError(f"cannot import {what} module {module!r} (from {target!r}): {exc}") from exc
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise ValueError(f"module {module!r} has no attribute {attr!r} (from {target!r})")
        obj = getattr(obj, part)
    return obj
