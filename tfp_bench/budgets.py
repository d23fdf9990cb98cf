"""Training budgets of the learned agents: how many expert demonstrations and optimiser
steps. ``quick`` is the default ``run`` (about 10 minutes of training on two cores; enough
for ShellGameTouch, not for the A1 tasks); ``full`` the first A1 ablation of
leaderboards/README.md; ``large`` the A1 budget at which manipulation is learned (about an
hour of one CPU core per agent)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Budget:
    """Attributes: demos, expert episodes on training seeds 0..demos-1; steps, optimiser steps."""

    demos: int
    steps: int

    def describe(self) -> str:
        return f"{self.demos} demos, {self.steps} steps"


BUDGETS: dict[str, Budget] = {"quick": Budget(100, 6000), "full": Budget(100, 20000), "large": Budget(300, 40000)}
BUDGET_HELP = " | ".join(f"{k} ({b.describe()})" for k, b in BUDGETS.items())


def get_budget(name: str) -> Budget:
    if name not in BUDGETS:
        raise ValueError(f"unknown budget {name!r}; valid: {', '.join(BUDGETS)}")
    return BUDGETS[name]


def budget_mismatch(ck: dict[str, Any], name: str, dataset_sha256: str | None) -> str | None:
    """Why checkpoint ``ck`` was not trained with budget ``name`` (its steps, and its dataset
    when the budget's dataset hash is known), or None when it was."""
    b = get_budget(name)
    steps = int(ck["train_config"]["steps"])
    if steps == b.steps and (dataset_sha256 is None or ck["dataset_sha256"] == dataset_sha256):
        return None
    return (f"was trained for {steps} steps on dataset {ck['dataset_sha256'][:12]}, not with budget {name!r} "
            f"({b.describe()})")
