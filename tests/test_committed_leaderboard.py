"""The leaderboard data committed in this repository: every entry is a valid results file
filed where ``submit`` would put it, and the rendered tables are up to date with them."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import pytest

from tfp_bench.board.leaderboard import (entry_path, entry_paths, load_entry_files,
                                   privileged_of, render_html, render_markdown)
from tfp_bench.board.marks import load_marks
from tfp_bench.board.schema import validate_results

# the repository's committed leaderboard (the library's default is ./leaderboards of the caller)
DEFAULT_DIR = Path(__file__).resolve().parents[1] / "leaderboards"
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


@pytest.mark.slow
def test_every_entry_renders_and_none_is_skipped():
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a skipped entry or unreadable verified.json would warn
        assert [e.path for e in load_entry_files(DEFAULT_DIR)] == ENTRIES
        render_markdown(DEFAULT_DIR)


def test_privileged_rows_are_the_privileged_agents():
    """The file's flag agrees with the agent's class for every entry (validation demands it)."""
    docs = [json.loads(p.read_text()) for p in ENTRIES]
    assert {d["agent"]["name"] for d in docs if privileged_of(d)} == {"oracle"}
    assert all(privileged_of(d) == d["agent"]["privileged"] for d in docs)


def test_dirty_entries_stay_and_are_flagged():
    dirty = [json.loads(p.read_text()) for p in ENTRIES]
    dirty = [d for d in dirty if d["code"]["git_dirty"]]
    assert dirty  # the committed board has some: they are kept, marked
    md = render_markdown(DEFAULT_DIR)
    assert md.count("+dirty |") == len(dirty)
    charts = render_html(DEFAULT_DIR).split("</p>", 1)[1]  # after the legend
    assert charts.count(" [dirty]") == len(dirty)


def test_every_committed_mark_stands_on_its_evidence():
    """No committed mark is refused: each names an entry, its bytes, and evidence that backs it."""
    marks, refused = load_marks(DEFAULT_DIR)
    assert refused == {}
    assert set(marks) <= {p.relative_to(DEFAULT_DIR).as_posix() for p in ENTRIES}


@pytest.mark.slow
def test_rendered_tables_match_the_entries():
    """Fails when an entry was added or edited without `tfp-bench leaderboard`."""
    assert (DEFAULT_DIR / "LEADERBOARD.md").read_text() == render_markdown(DEFAULT_DIR) + "\n"
    assert (DEFAULT_DIR / "index.html").read_text() == render_html(DEFAULT_DIR) + "\n"
