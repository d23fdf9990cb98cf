"""Training budgets of the learned agents: how many expert demonstrations and optimiser
steps. ``standard`` is the default (``DEFAULT_BUDGET``) of every command; ``quick`` about
10 minutes of training on two cores (enough for ShellGameTouch, not for the A1 tasks);
``long`` the first A1 ablation of the leaderboard (spelled ``full`` before, which still
works with a deprecation warning); ``large`` the A1 budget at which manipulation is
learned (about an hour of one CPU core per agent); ``dart`` ``standard`` on
demonstrations with the task's DART noise injected (``TaskSpec.demo_noise``)."""

from __future__ import annotations

import warnings
from dataclasses import dataclass


@dataclass(frozen=True)
class Budget:
    """Attributes: demos, expert episodes on training seeds 0..demos-1; steps, optimiser
    steps; inject_noise, whether the demonstrations are collected with the task's DART
    noise (``TaskSpec.demo_noise``) on the expert's executed actions."""

    demos: int
    steps: int
    inject_noise: bool = False

    def describe(self) -> str:
        return f"{self.demos} demos, {self.steps} steps" + (", noise-injected demos" if self.inject_noise else "")


BUDGETS: dict[str, Budget] = {"quick": Budget(100, 6000), "standard": Budget(200, 10000), "long": Budget(100, 20000),
                               "large": Budget(300, 40000), "dart": Budget(200, 10000, inject_noise=True)}
#: the budget of every command when none is given
DEFAULT_BUDGET = "standard"
#: earlier names, still accepted with a deprecation warning ("full" is also a schedule)
RENAMED: dict[str, str] = {"full": "long"}
BUDGET_HELP = " | ".join(f"{k} ({b.describe()})" for k, b in BUDGETS.items())


def get_budget(name: str) -> Budget:
    """The budget of a name, or ValueError listing the valid ones."""
    return BUDGETS[canonical_budget(name)]


def canonical_budget(name: str) -> str:
    """``name``, or the current name of a renamed budget (with a DeprecationWarning);
    ValueError listing the valid ones for an unknown name."""
    if name in RENAMED:
        warnings.warn(f"budget {name!r} is now called {RENAMED[name]!r}", FutureWarning, stacklevel=3)
        return RENAMED[name]
    if name not in BUDGETS:
        raise ValueError(f"unknown budget {name!r}; valid: {', '.join(BUDGETS)}")
    return name


def budget_label(name: str, steps: int = 0) -> str:
    """The budget part of a checkpoint's name: ``name``, or ``name-<steps>steps`` when
    ``steps`` (0: the budget's own) overrides the budget's optimiser steps.

    Example:
        >>> budget_label("quick"), budget_label("quick", 6000), budget_label("quick", 150)
        ('quick', 'quick', 'quick-150steps')
    """
    name = canonical_budget(name)
    b = BUDGETS[name]
    return name if steps in (0, b.steps) else f"{name}-{int(steps)}steps"
