"""The examples in the package's docstrings run and print what they say (CI runs them here)."""

from __future__ import annotations

import doctest
import importlib
import pkgutil
import tomllib
from pathlib import Path

import pytest

from .conftest import require_simulator


# the packages the distribution installs, as pyproject.toml lists them
PACKAGES = tomllib.loads((Path(__file__).parents[1] / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]


def _modules() -> list[str]:
    """Every module of the installed packages (the editable install maps envs/ and agents/
    into tfp_bench, so each package's own path is listed, not only tfp_bench's)."""
    out = set(PACKAGES)
    for pkg in PACKAGES:
        path = importlib.import_module(pkg).__path__
        out.update(f"{pkg}.{m.name}" for m in pkgutil.iter_modules(path) if not m.ispkg)
    return sorted(out)


# modules that import an optional simulator at import time, and that simulator
NEEDS = {"tfp_bench.envs.shell_game.task": "maniskill"}


@pytest.mark.parametrize("module", _modules())
def test_docstring_examples(module):
    if module in NEEDS:
        require_simulator(NEEDS[module])
    mod = importlib.import_module(module)
    finder, runner = doctest.DocTestFinder(), doctest.DocTestRunner(optionflags=doctest.ELLIPSIS)
    for test in finder.find(mod, module):
        runner.run(test)
    result = runner.summarize(verbose=False)
    assert result.failed == 0, f"{result.failed} of {result.attempted} docstring examples in {module} failed"


def test_the_examples_are_found():
    """Guard against a finder that silently finds nothing (the executor's example was once
    never run, and failed)."""
    assert "tfp_bench.envs.registry" in _modules() and "tfp_bench.agents.memory" in _modules()
    mods = ["tfp_bench.harness.executor", "tfp_bench.core.seeds", "tfp_bench.agents.checkpoint", "tfp_bench.core.budgets"]
    found = {m: sum(len(t.examples) for t in doctest.DocTestFinder().find(importlib.import_module(m), m))
             for m in mods}
    assert all(n > 0 for n in found.values()), found
