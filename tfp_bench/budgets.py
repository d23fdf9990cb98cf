"""Training budgets of the learned agents: how many expert demonstrations and optimiser
steps. ``quick`` is the default ``run`` (about 10 minutes of training on two cores; enough
for ShellGameTouch, not for the A1 tasks); ``full`` the first A1 ablation of
leaderboards/README.md; ``large`` the A1 budget at which manipulation is learned (about an
hour of one CPU core per agent)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Budget:
    """Attributes: demos, expert episodes on training seeds 0..demos-1; steps, optimiser steps."""

    demos: int
    steps: int

    def describe(self) -> str:
        return f"{self.demos} demos, {self.steps} steps"


BUDGETS: dict[str, Budget] = {"quick": Budget(100, 6000), "standard": Budget(200, 10000), "full": Budget(100, 20000),
                               "large": Budget(300, 40000)}
BUDGET_HELP = " | ".join(f"{k} ({b.describe()})" for k, b in BUDGETS.items())


def get_budget(name: str) -> Budget:
    """The budget of a name, or ValueError listing the valid ones."""
    if name not in BUDGETS:
        raise ValueError(f"unknown budget {name!r}; valid: {', '.join(BUDGETS)}")
    return BUDGETS[name]


def budget_label(name: str, steps: int = 0) -> str:
    """The budget part of a checkpoint's name: ``name``, or ``name-<steps>steps`` when
    ``steps`` (0: the budget's own) overrides the budget's optimiser steps.

    Example:
        >>> budget_label("quick"), budget_label("quick", 6000), budget_label("quick", 150)
        ('quick', 'quick', 'quick-150steps')
    """
    b = get_budget(name)
    return name if steps in (0, b.steps) else f"{name}-{int(steps)}steps"
