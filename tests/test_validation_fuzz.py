"""Fuzzing the validator with mutated real entries: ``validate_results`` only ever returns its
list of problems, and every document it accepts renders.

The committed entries are mutated at random fields (random JSON values of random types,
integers beyond any float, NaN and infinities, deep nesting, long strings, deleted and added
keys), sometimes with the config hash and summary recomputed so that the mutation itself is
what the validator has to judge. Seeded (``derandomize``), so every run checks the same cases.
"""

from __future__ import annotations

import copy
import json
import tempfile
import warnings
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from tfp_bench.board.leaderboard import (LeaderboardWarning, SubmissionError, entry_path, entry_paths,
                                   md_cell, render_html, render_markdown, submit)
from tfp_bench.harness.results import config_hash, summarize
from tfp_bench.board.schema import MAX_EPISODES, validate_results

REPO_BOARD = Path(__file__).resolve().parents[1] / "leaderboards"  # the committed entries
BASES = [json.loads(p.read_text()) for p in entry_paths(REPO_BOARD)]
SAFETY_NET = "(file): could not be checked"

#: fields the renderers, the file naming and compare read: mutated more often than the rest
HOT_PATHS = [
    ("agent", "name"), ("agent", "privileged"), ("agent", "config"), ("agent", "config", "train"),
    ("agent", "config", "train", "steps"), ("agent", "config", "train", "mode"), ("agent", "config", "dataset_sha256"),
    ("agent", "config_hash"), ("agent", "checkpoint_sha256"), ("code",), ("code", "git_commit"),
    ("code", "git_dirty"), ("created",), ("track",), ("env", "id"), ("env", "version"), ("executor", "schedule"),
    ("executor", "params"), ("summary", "success_rate"), ("summary", "wilson95"), ("summary", "episodes"),
    ("summary", "successes"), ("seeds",), ("episodes",), ("episodes", 0), ("episodes", 0, "dt_mean"),
    ("episodes", 0, "success"), ("episodes", 0, "failure_tag"), ("episodes", 0, "stage"), ("episodes", 0, "seed"),
    ("schema_version",),
]
HOSTILE_TEXT = ["<script>alert(1)</script>", "<img src=x onerror=alert(1)>", "a | b |\n| c", "x\n\n## forged",
                "oracle", "gru", "tfp_bench.agents.scripted:OracleAgent", "tests.plugin_agent:NotAnAgent",
                "no.such.module:Agent", ".relative:Agent", "a:b:c", "eatb", "2026-12-13", "2026-12-13T04:01:33+00:00",
                "9999-12-31T23:59:59+14:00", "ab" * 20, "0" * 64, "", " ", "\x00", "\u202e", "state", "adaptive"]
#: integers beyond a float (10**400 overflows float division) or beyond JSON's exact range
huge_ints = st.sampled_from([(10, 400), (-10, 400), (2, 53), (2, 63), (-2, 64), (10, 4000)]).map(
    lambda be: (1 if be[0] > 0 else -1) * abs(be[0]) ** be[1])

leaves = st.one_of(
    st.none(), st.booleans(), st.integers(), huge_ints,
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=12), st.sampled_from(HOSTILE_TEXT),
)
json_values = st.recursive(leaves, lambda inner: st.lists(inner, max_size=4)
                           | st.dictionaries(st.text(max_size=6), inner, max_size=4), max_leaves=10)


def _nest(depth: int) -> Any:
    value: Any = []
    for _ in range(depth):
        value = [value]
    return value


special_values = st.one_of(
    st.integers(20, 3000).map(_nest),
    st.integers(1_000, 200_000).map(lambda n: "x" * n),
    st.integers(MAX_EPISODES - 1, MAX_EPISODES + 2).map(lambda n: [1_000_000] * n),
)
values = st.one_of(json_values, json_values, json_values, special_values)


def _walk(doc: Any, data: st.DataObject) -> tuple[Any, Any] | None:
    """A random (container, key) inside ``doc``, or None when doc is not a container."""
    if not isinstance(doc, (dict, list)) or not doc:
        return None
    parent, key = doc, data.draw(st.sampled_from(sorted(doc)) if isinstance(doc, dict)
                                 else st.integers(0, len(doc) - 1))
    while isinstance(parent[key], (dict, list)) and parent[key] and data.draw(st.booleans()):
        child = parent[key]
        parent, key = child, data.draw(st.sampled_from(sorted(child)) if isinstance(child, dict)
                                       else st.integers(0, len(child) - 1))
    return parent, key


def _at(doc: Any, path: tuple) -> tuple[Any, Any] | None:
    """(container, key) of a hot path when its parents exist."""
    cur = doc
    for part in path[:-1]:
        if isinstance(cur, dict) and part in cur or isinstance(cur, list) and isinstance(part, int) and part < len(cur):
            cur = cur[part]
        else:
            return None
    return (cur, path[-1]) if isinstance(cur, (dict, list)) else None


def _mutate_once(doc: Any, data: st.DataObject) -> None:
    """One mutation: set a hot path or a random place to a random value, delete a key, or add one."""
    spot = _at(doc, data.draw(st.sampled_from(HOT_PATHS))) if data.draw(st.booleans()) else _walk(doc, data)
    if spot is None:
        return
    parent, key = spot
    if isinstance(parent, list) and not (isinstance(key, int) and key < len(parent)):
        return
    op = data.draw(st.sampled_from(["set", "set", "set", "delete", "add"]))
    if op == "set":
        parent[key] = data.draw(values)
    elif op == "delete":
        if isinstance(parent, list) or key in parent:
            del parent[key]
    elif isinstance(parent, dict):
        parent[data.draw(st.text(max_size=8))] = data.draw(values)
    else:
        parent.append(data.draw(values))


def _repair(doc: Any) -> None:
    """Recompute the config hash and the summary where possible, so that a mutation of the
    config or of an episode is judged by itself and not only by the derived fields."""
    if not isinstance(doc, dict):
        return
    agent, episodes = doc.get("agent"), doc.get("episodes")
    try:
        if isinstance(agent, dict) and isinstance(agent.get("config"), dict):
            agent["config_hash"] = config_hash(agent["config"])
        if isinstance(episodes, list) and episodes and all(isinstance(e, dict) and "success" in e for e in episodes):
            doc["summary"] = summarize(episodes)
    except Exception:  # an unhashable or unserialisable mutation: leave the document as it is
        pass


@st.composite
def mutated_documents(draw: st.DrawFn) -> Any:
    data = draw(st.data())
    if draw(st.integers(0, 49)) == 0:
        return draw(values)  # not even an object
    doc = copy.deepcopy(draw(st.sampled_from(BASES)))
    for _ in range(draw(st.integers(1, 4))):
        _mutate_once(doc, data)
    if draw(st.booleans()):
        _repair(doc)
    return doc


def _check_renders(doc: dict[str, Any]) -> None:
    """An accepted document, filed on an empty leaderboard, renders as one row without warnings."""
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        dest = entry_path(doc, root)
        dest.parent.mkdir(parents=True)
        dest.write_text(json.dumps(doc, allow_nan=False))
        with warnings.catch_warnings():
            warnings.simplefilter("error", LeaderboardWarning)  # the entry was not skipped
            md, html_text = render_markdown(root), render_html(root)
    assert f"| {md_cell(doc['agent']['name'])}" in md
    assert "<script" not in md and "<script" not in html_text


@settings(max_examples=600, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@pytest.mark.slow
@given(mutated_documents())
def test_validator_only_returns_problems_and_accepted_files_render(doc):
    problems = validate_results(doc)
    assert isinstance(problems, list) and all(isinstance(p, str) for p in problems)
    assert not any(p.startswith(SAFETY_NET) for p in problems), problems  # no check broke on the input
    event("accepted" if not problems else "rejected")
    if not problems:
        _check_renders(doc)


def _text_mutations() -> st.SearchStrategy[bytes]:
    """A committed entry's bytes, cut, spliced with random bytes, or with a number replaced."""
    base = st.sampled_from([p.read_bytes() for p in entry_paths(REPO_BOARD)[:6]])
    cut = st.tuples(base, st.floats(0, 1)).map(lambda t: t[0][: int(len(t[0]) * t[1])])
    spliced = st.tuples(base, st.floats(0, 1), st.binary(max_size=16)).map(
        lambda t: t[0][: int(len(t[0]) * t[1])] + t[2] + t[0][int(len(t[0]) * t[1]):])
    numbers = st.tuples(base, st.sampled_from([b"NaN", b"-Infinity", b"1e400", b"9" * 5000, b"[" * 5000, b"true"])).map(
        lambda t: t[0].replace(b"0.05", t[1], 1))
    return st.one_of(cut, spliced, numbers)


@settings(max_examples=300, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(_text_mutations())
def test_submit_only_raises_submission_error(content):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "results.json"
        path.write_bytes(content)
        try:
            submit(path, Path(tmp) / "lb", allow_dirty=True)
            event("accepted")
        except SubmissionError as exc:
            event("rejected")
            assert exc.problems and not any(p.startswith(SAFETY_NET) for p in exc.problems)
