"""The documentation states what the code defines: the README's generated results block is
current, the front page stays short, and the facts the docs repeat (memories, the default
budget, the commands, the perturbation dimensions, file paths, links) match the code."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from tfp_bench.agents.memory import MEMORIES
from tfp_bench.board import leaderboard
from tfp_bench.core import budgets
from tfp_bench.envs.registry import TASKS
from tfp_bench.envs.perturbation import DIMENSIONS

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = sorted([README, ROOT / "CONTRIBUTING.md", ROOT / "benchmarks/README.md", *(ROOT / "docs").glob("*.md"),
               *(ROOT / "leaderboards").glob("*.md"), *(ROOT / "leaderboards/tasks").glob("*.md")])
WRITTEN = [p for p in DOCS if p.name != "LEADERBOARD.md"]  # LEADERBOARD.md is rendered from the entries
ALL_DIMS = DIMENSIONS  # the built-in seven


def _text(path: Path) -> str:
    return path.read_text(encoding="utf-8")


def _readme_block() -> str:
    text = _text(README)
    start, end = text.index(leaderboard.README_START), text.index(leaderboard.README_END)
    return text[start + len(leaderboard.README_START):end].strip("\n")


def _command_block() -> str:
    text = _text(README)
    section = text[text.index("## Commands"):]
    return section[section.index("```bash"):section.index("```\n", section.index("```bash") + 7)]


def test_readme_results_block_is_what_the_leaderboard_renders():
    expected = leaderboard.render_headline(ROOT / "leaderboards", link_prefix="leaderboards/")
    assert _readme_block() == expected, "stale: run `tfp-bench leaderboard` in the repository root"


def test_readme_results_block_links_every_task_page():
    for link in re.findall(r"\]\((leaderboards/tasks/[^)]+)\)", _readme_block()):
        assert (ROOT / link).is_file(), link


def test_readme_is_a_front_page():
    assert len(_text(README).splitlines()) <= 120


def test_readme_set_up_commands():
    text = _text(README)
    assert "bash scripts/setup.sh && .venv/bin/tfp-bench run\n" in text
    assert "bash .ci/run\n" in text and (ROOT / ".ci/run").is_file()


@pytest.mark.parametrize("path", WRITTEN, ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_resolve(path):
    for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", _text(path)):
        if "://" in target or target.startswith("mailto:"):
            continue
        assert (path.parent / target).exists(), f"{path.relative_to(ROOT)} links to missing {target}"


@pytest.mark.parametrize("path", WRITTEN, ids=lambda p: str(p.relative_to(ROOT)))
def test_named_repository_files_exist(path):
    """Every ``tfp_bench/...``, ``envs/...`` (etc.) file a doc names exists: no old module paths."""
    text = _text(path)
    for name in set(re.findall(r"(?<![\w./-])((?:tfp_bench|envs|agents|scripts|benchmarks|tests|sweeps)/"
                               r"[\w./-]*\.(?:py|sh|toml|txt|md))", text)):
        if "cup_shuffle" in name:  # CONTRIBUTING's worked example of a new task
            continue
        assert (ROOT / name).exists(), f"{path.relative_to(ROOT)} names missing {name}"


@pytest.mark.parametrize("path", WRITTEN + [ROOT / "pyproject.toml", ROOT / "envs/rendering.py"],
                         ids=lambda p: str(p.relative_to(ROOT)))
def test_no_pointers_outside_the_repository(path):
    text = _text(path)
    assert "platform.md" not in text


def test_memory_list():
    names = tuple(MEMORIES)  # the built-in rows (memory_names() adds installed plug-ins)
    text = _text(README)
    words = {5: "five", 6: "six", 7: "seven", 8: "eight", 9: "nine", 10: "ten"}
    assert f"{words[len(names)]} memories" in text  # the count the front page states is the table's
    for name in names:
        assert f"`{name}`" in text, name
    for path in WRITTEN:
        assert not re.search(r"\bsix learned (memory )?agents\b", _text(path)), path


def test_default_budget():
    default = budgets.DEFAULT_BUDGET
    assert default == "standard"
    assert f"`{default}` budget" in _text(README)
    assert f"`{default}` is the default of every command" in _text(ROOT / "docs/protocol.md")
    assert f"``{default}`` is the default" in budgets.__doc__
    for path in WRITTEN:
        for other in set(budgets.BUDGETS) - {default}:
            assert not re.search(rf"`{other}` is (what `tfp-bench run` uses|the default)", _text(path)), path


def _registered_commands() -> set[str]:
    from tfp_bench.cli import app

    names = {c.name or c.callback.__name__ for c in app.registered_commands}
    return names | {g.name for g in app.registered_groups}


def test_every_command_is_listed():
    import tfp_bench.cli

    commands = _registered_commands()
    assert {"serve", "sweep", "leaderboard", "analyze"} <= commands
    listed = set(re.findall(r"\b([a-z]+)\b", tfp_bench.cli.__doc__.split(".")[0]))
    block = _command_block()
    for name in commands:
        assert name in listed, f"{name} missing from tfp_bench/cli/__init__.py's docstring"
        assert f"tfp-bench {name} " in block or f"tfp-bench {name}\n" in block, f"{name} missing from README"


def test_perturbation_dimensions_per_task():
    """The README names the tasks that refuse a dimension, as every task's class says
    (``TaskEnv.perturbation_dims``: the dimensions it has a hook for)."""
    text = " ".join(_text(README).split())
    refusing = dict(re.findall(r"`(TFP/[\w-]+)` refuses `(\w+)`", text))
    assert refusing == {"TFP/OccludedIntercept-v0": "layout"}
    for env_id, spec in TASKS.items():
        dims = set(spec.env_class().perturbation_dims())
        expected = set(ALL_DIMS) - ({refusing[env_id]} if env_id in refusing else set())
        assert dims == expected, env_id
    perturbations = " ".join(_text(ROOT / "docs/perturbations.md").split())
    assert "OccludedIntercept: not `layout`" in perturbations
    for path in WRITTEN:
        assert "A1 tasks, the LIBERO suites and ShellGameTouch take all seven" not in " ".join(_text(path).split())
