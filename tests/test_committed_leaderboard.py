"""The leaderboard data committed in this repository: every entry is a valid results file
filed where ``submit`` would put it, and the rendered tables are up to date with them."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tfp_bench.leaderboard import DEFAULT_DIR, entry_path, entry_paths, render_html, render_markdown
from tfp_bench.validation import validate_results

ENTRIES = entry_paths(DEFAULT_DIR)
RESULTS_ELSEWHERE = sorted((DEFAULT_DIR / "diagnostics").glob("*.json"))


def test_there_are_committed_entries():
    assert len(ENTRIES) >= 20, ENTRIES


@pytest.mark.parametrize("path", ENTRIES + RESULTS_ELSEWHERE, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_each_committed_results_file_validates(path: Path):
    assert validate_results(json.loads(path.read_text())) == []


@pytest.mark.parametrize("path", ENTRIES, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_each_entry_is_where_submit_puts_it(path: Path):
    assert entry_path(json.loads(path.read_text()), DEFAULT_DIR) == path


def test_rendered_tables_match_the_entries():
    """Fails when an entry was added or edited without `tfp-bench leaderboard`."""
    assert (DEFAULT_DIR / "LEADERBOARD.md").read_text() == render_markdown(DEFAULT_DIR) + "\n"
    assert (DEFAULT_DIR / "index.html").read_text() == render_html(DEFAULT_DIR) + "\n"
