"""Submission validation, the leaderboard files, and the rendered tables."""

from __future__ import annotations

import hashlib
import json
import re
import warnings

import pytest

from tfp_bench.agents.registry import is_learned
from tfp_bench.board import leaderboard
from tfp_bench.harness.executor import ExecutorConfig
from tfp_bench.board.page_plots import REPORTED_COLOUR, SCHEDULE_COLOURS
from tfp_bench.board.leaderboard import (LeaderboardWarning, SubmissionError, entry_path, load_entries, md_cell,
                                         privileged_of, render, render_html, render_markdown, submit)
from tfp_bench.board.marks import load_marks, write_mark
from tfp_bench.core.seeds import test_seeds as eval_seeds
from tfp_bench.harness.results import build_results, config_hash
from tfp_bench.board.schema import MAX_EPISODES, MAX_FILE_BYTES, validate_results

CLEAN = {"package_version": "0.1.0", "git_commit": "ab" * 20, "git_dirty": False}
SHA = "1c53506d7a29515090d4ba38419eae982bd8e46b7903dabb5774b8f0a03e799d"


def make_doc(successes: int = 80, n: int = 100, agent: str = "gru", privileged: bool = False,
             code: dict | None = None, schedule: str = "adaptive") -> dict:
    seeds = eval_seeds(n)
    eps = [{"seed": s, "success": i < successes, "steps": 450, "queries": 48, "dt_mean": 0.47,
            "dt_std": 0.08, "dt_cv": 0.17, "failure_tag": None if i < successes else "Repeat"}
           for i, s in enumerate(seeds)]
    doc = build_results(env_id="TFP/ObjectSwap-v0", max_episode_steps=450, track="state", agent_name=agent,
                        agent_config={"memory": agent, "d_h": 256}, checkpoint=None, privileged=privileged,
                        executor_params=ExecutorConfig(schedule=schedule).to_dict(), control_dt=0.05, seeds=seeds,
                        episodes=eps,
                        code=dict(code or CLEAN))
    if is_learned(agent):   # a learned entry records its checkpoint (else it could never be re-run)
        doc["agent"]["checkpoint_sha256"] = "cd" * 32
    return doc


def put(tmp_path, doc, name="results.json"):
    path = tmp_path / name
    path.write_text(json.dumps(doc))
    return path


def table_rows(md: str) -> list[list[str]]:
    """The cells of every data row of every table but the failure-tag section's (split at
    unescaped pipes)."""
    rows = []
    md = re.sub(r"^## Failure tags$.*?(?=^# |\Z)", "", md, flags=re.M | re.S)
    for line in md.splitlines():
        if line.startswith("|") and not line.startswith(("| agent", "|---")):
            rows.append([c.strip() for c in re.split(r"(?<!\\)\|", line)[1:-1]])
    return rows


def test_good_file_is_accepted_and_rendered(tmp_path):
    doc = make_doc()
    dest = submit(put(tmp_path, doc), tmp_path / "lb")
    assert dest.parent == tmp_path / "lb" / "state" / "TFP_ObjectSwap-v0"
    assert json.loads(dest.read_text())["summary"]["successes"] == 80
    (tmp_path / "lb" / "reported.json").write_text(json.dumps({"rows": [
        {"env_id": "TFP/ObjectSwap-v0", "track": "state", "agent": "TFP", "rate": 75.0, "low": 53.1,
         "high": 88.8, "episodes": 20, "source": "paper, real A1 robot"}]}))
    md_path, html_path = render(tmp_path / "lb")
    md = md_path.read_text()
    assert "| gru | 80.0 | [71.1, 86.7] | 100 | adaptive | - |" in md  # no train config: no training label
    assert "*TFP (reported: paper, real A1 robot)* | 75.0 | [53.1, 88.8] | 20 |" in md
    assert md.index("| gru |") < md.index("*TFP (reported")  # measured rows first
    html = html_path.read_text()
    # one success plot (the measured bar in the schedule's colour, the reported one grey) and the dt plot
    assert html.count("data-kind='success'") == 1 and html.count("data-kind='dt'") == 1 and html.count("<svg") == 2
    assert REPORTED_COLOUR in html and SCHEDULE_COLOURS["adaptive"] in html


def test_rows_are_grouped_by_schedule_protocol_first(tmp_path):
    lb = tmp_path / "lb"
    for agent, k, schedule in (("gru", 90, "random"), ("tfp", 40, "adaptive"), ("tfp", 95, "jitter"),
                               ("gru", 60, "adaptive"), ("tfp", 70, "full")):
        submit(put(tmp_path, make_doc(k, agent=agent, schedule=schedule)), lb)
    order = [(r[0], r[4], r[1]) for r in table_rows(render_markdown(lb))]
    assert order == [("gru", "adaptive", "60.0"), ("tfp", "adaptive", "40.0"), ("tfp", "full", "70.0"),
                     ("gru", "random", "90.0"), ("tfp", "jitter", "95.0")]


def test_only_track_folders_are_entries(tmp_path):
    """Files kept beside the entries (diagnostics/<topic>/...) never reach the tables."""
    lb = tmp_path / "lb"
    submit(put(tmp_path, make_doc(80)), lb)
    side = lb / "diagnostics" / "old_layout"
    side.mkdir(parents=True)
    (side / "tfp_large.json").write_text(json.dumps(make_doc(6, agent="tfp")))
    assert [d["agent"]["name"] for d in load_entries(lb)] == ["gru"]
    assert "| tfp |" not in render(lb)[0].read_text()


def test_training_label_tells_budgets_apart(tmp_path):
    from tfp_bench.board.leaderboard import training_label

    assert training_label({"train": {"steps": 40000, "mode": "eatb"}, "dataset_sha256": SHA}) == "40k steps, data 1c53506d"
    assert training_label({"train": {"steps": 6500, "mode": "shuffled"}}) == "6500 steps (shuffled)"
    # training seeds of one recipe are told apart
    assert training_label({"train": {"steps": 10000, "mode": "eatb", "seed": 2}, "dataset_sha256": SHA}) \
        == "10k steps, seed 2, data 1c53506d"
    assert training_label({"train": {"steps": 10000, "seed": "x"}}) == "10k steps"
    assert training_label({"memory": "gru"}) == "-"
    assert training_label({"train": {"steps": "abc"}}) == "-"  # never raises on a bad config
    root = tmp_path / "lb"
    for steps, successes in ((20000, 6), (40000, 23)):
        doc = make_doc(successes=successes, agent="tfp")
        doc["agent"]["config"] = {"train": {"steps": steps, "mode": "eatb"}, "dataset_sha256": SHA}
        doc["agent"]["config_hash"] = config_hash(doc["agent"]["config"])
        submit(put(tmp_path, doc, f"r{steps}.json"), root)
    md = render(root)[0].read_text()
    assert "| tfp | 23.0 | [15.8, 32.2] | 100 | adaptive | 40k steps, data 1c53506d |" in md
    assert "| tfp | 6.0 | [2.8, 12.5] | 100 | adaptive | 20k steps, data 1c53506d |" in md


def _set(path: str, value):
    """A mutation that sets the dotted ``path`` (list indices as numbers) to ``value``."""
    def mutate(d):
        *parents, last = path.split(".")
        for part in parents:
            d = d[int(part)] if isinstance(d, list) else d[part]
        d[int(last) if isinstance(d, list) else last] = value
    return mutate


def _set_config(key: str, value):
    """A mutation of agent.config that keeps config_hash matching (so only ``key`` is wrong)."""
    def mutate(d):
        d["agent"]["config"][key] = value
        d["agent"]["config_hash"] = config_hash(d["agent"]["config"])
    return mutate


def _nest(depth: int):
    value: list = []
    for _ in range(depth):
        value = [value]
    return value


@pytest.mark.parametrize("mutate,expected", [
    (lambda d: d["summary"].__setitem__("successes", 81), "summary.successes: 81, but 80 episode records succeed"),
    (lambda d: d.__setitem__("seeds", d["seeds"][:-1] + [5]), "seeds: must be the protocol's first 100 test seeds"),
    (lambda d: d["episodes"][3].__setitem__("failure_tag", "Oops"),
     "episodes[3].failure_tag: a successful episode has tag 'Oops'"),
    (lambda d: d["episodes"][90].__setitem__("failure_tag", None), "episodes[90].failure_tag: expected one of Stage"),
    (lambda d: d["env"].__setitem__("id", "TFP/Nope-v0"), "env.id: unknown env 'TFP/Nope-v0'"),
    (lambda d: d.__setitem__("track", "depth"), "track: expected one of state, rgb, state+rgb for TFP/ObjectSwap-v0, got 'depth'"),
    (lambda d: d["agent"]["config"].__setitem__("d_h", 512), "agent.config_hash: does not match agent.config"),
    (lambda d: d["summary"].__setitem__("wilson95", [0.1, 0.9]), "summary.wilson95: [0.1, 0.9] != Wilson interval of 80/100"),
    (lambda d: d["executor"].__setitem__("schedule", "often"), "executor.schedule: expected one of full, adaptive"),
    (lambda d: d.pop("episodes"), "episodes: missing"),
    (lambda d: d["episodes"][0].pop("steps"), "episodes[0]: missing steps"),
    (lambda d: d["episodes"][5].__setitem__("stage", -1), "episodes[5].stage: expected a non-negative integer, got -1"),
    # every field a renderer or compare reads has its JSON type
    (_set("code.git_commit", 12345), "code.git_commit: expected 40 or 64 hex digits or null, got 12345"),
    (_set("code.git_commit", "<script>"), "code.git_commit: expected 40 or 64 hex digits or null, got '<script>'"),
    (_set("code.git_dirty", 1), "code.git_dirty: expected true or false (null only with a null git_commit), got 1"),
    (_set("code.git_dirty", None), "code.git_dirty: expected true or false (null only with a null git_commit)"),
    (_set_config("train", {"steps": "abc"}), "agent.config.train.steps: expected a non-negative integer, got 'abc'"),
    (_set_config("train", {"steps": 1.5}), "agent.config.train.steps: expected a non-negative integer, got 1.5"),
    (_set_config("train", {"steps": True}), "agent.config.train.steps: expected a non-negative integer, got true"),
    (_set_config("train", "x"), "agent.config.train: expected an object, got 'x'"),
    (_set_config("train", {"steps": 10, "mode": 5}), "agent.config.train.mode: expected 1-32 characters"),
    (_set_config("train", {"steps": 10, "mode": "a|b\n## x"}), "agent.config.train.mode: expected 1-32 characters"),
    (_set_config("dataset_sha256", 12345), "agent.config.dataset_sha256: expected 64 hex digits or null, got 12345"),
    (_set("agent.name", "<img src=x onerror=alert(1)>"), "agent.name: expected 1-100 characters from letters"),
    (_set("agent.name", "gru (privileged reference)"), "agent.name: expected 1-100 characters from letters"),
    (_set("agent.name", "x" * 101), "agent.name: expected 1-100 characters from letters"),
    (_set("agent.privileged", 0), "agent.privileged: expected true or false, got 0"),
    (_set("episodes.0.dt_mean", "fast"), "episodes[0].dt_mean: expected a finite non-negative number, got 'fast'"),
    (_set("episodes.0.dt_cv", True), "episodes[0].dt_cv: expected a finite non-negative number, got true"),
    (_set("episodes.0.dt_std", float("nan")), "episodes[0].dt_std: expected a finite number, got nan"),
    (_set("episodes.0.dt_std", float("inf")), "episodes[0].dt_std: expected a finite number, got inf"),
    (_set("episodes.0.success", 1), "episodes[0].success: expected true or false, got 1"),
    (_set("episodes.0.seed", 1000000.0), "episodes[0].seed: expected a non-negative integer, got 1000000.0"),
    (_set("created", "yesterday"), "created: expected an ISO 8601 date-time string"),
    (_set("created", 20261213), "created: expected an ISO 8601 date-time string"),
    (_set("executor.control_dt", "x"), "executor.control_dt: expected a positive number, got 'x'"),
    (_set("schema_version", True), "schema_version: expected 1, got true"),
    # bounded numbers and nesting: no OverflowError / RecursionError escapes
    (_set("summary.successes", 10 ** 400), "summary.successes: expected an integer within +-9007199254740991, "
                                           "got an integer of about 401 digits"),
    (_set("summary.episodes", -10 ** 400), "summary.episodes: expected an integer within +-9007199254740991"),
    (_set("machine.deep", _nest(5000)), "machine.deep"),
])
def test_bad_files_are_rejected_with_field_paths(mutate, expected):
    doc = make_doc()
    mutate(doc)
    problems = validate_results(doc)
    assert any(p.startswith(expected) for p in problems), problems


def test_validator_returns_problems_for_any_value():
    """Whatever it is given, validate_results returns its list, never an exception."""
    for value in (None, 3, "x", [], [1], 10 ** 400, float("nan"), {"schema": 10 ** 400}, {"agent": []},
                  {"episodes": [None, 1, {"seed": 10 ** 400}]}, {"summary": {"episodes": 10 ** 400, "successes": 1}}):
        problems = validate_results(value)
        assert problems and all(isinstance(p, str) for p in problems)


def test_episode_count_is_capped():
    doc = make_doc(successes=5, n=MAX_EPISODES + 1)
    problems = validate_results(doc)
    assert f"seeds: expected at most {MAX_EPISODES} seeds, got {MAX_EPISODES + 1}" in problems
    assert f"episodes: expected at most {MAX_EPISODES} records, got {MAX_EPISODES + 1}" in problems
    assert validate_results(make_doc(successes=5, n=MAX_EPISODES)) == []


def test_too_few_episodes_and_every_problem_is_listed(tmp_path):
    doc = make_doc(successes=8, n=10)
    doc["track"] = "depth"
    with pytest.raises(SubmissionError) as err:
        submit(put(tmp_path, doc), tmp_path / "lb")
    assert "seeds: 10 episodes, the protocol needs at least 100" in err.value.problems
    assert any(p.startswith("track:") for p in err.value.problems)
    assert not (tmp_path / "lb").exists()


@pytest.mark.parametrize("content,expected", [
    (b"{", r"cannot read JSON"),
    (b"\xff\xfe garbage", r"expected UTF-8 text"),
    (b"[" * 100_000 + b"]" * 100_000, r"cannot read JSON: nested too deeply"),
    (b'{"a": ' + b"9" * 5000 + b"}", r"cannot read JSON: Exceeds the limit"),
])
def test_unreadable_file_is_rejected(tmp_path, content, expected):
    path = tmp_path / "r.json"
    path.write_bytes(content)
    with pytest.raises(SubmissionError, match=expected):
        submit(path, tmp_path)


def test_file_size_is_capped_before_parsing(tmp_path):
    """Not JSON at all, yet the size is what is reported: the cap comes before parsing."""
    path = tmp_path / "big.json"
    path.write_bytes(b"x" * (MAX_FILE_BYTES + 1))
    with pytest.raises(SubmissionError) as err:
        submit(path, tmp_path / "lb")
    assert err.value.problems == [f"(file): expected at most {MAX_FILE_BYTES:,} bytes, got {MAX_FILE_BYTES + 1:,}"]
    with pytest.raises(SubmissionError, match="expected a regular file"):
        submit(tmp_path, tmp_path / "lb")


# ------------------------------------------------------------------ escaping
HOSTILE = ["<script>alert(1)</script>", "<img src=x onerror=alert(1)>",
           "x | 100.0 | [99.0, 100.0] | 100 | adaptive | - | 2026-12-13 | deadbeef | - |\n| forged",
           "gru\n\n## TFP/Forged-v0 — state track\n\n| a |", "a\u2028b\u202ec\rd",
           "[link](javascript:alert(1)) *x* _y_ `z`"]


@pytest.mark.parametrize("text", HOSTILE)
def test_md_cell_is_one_inert_cell(text):
    cell = md_cell(text)
    assert "\n" not in cell and "\r" not in cell and "<" not in cell and ">" not in cell
    assert re.search(r"(?<!\\)[|*_`\[\]]", cell) is None  # every table/emphasis/code/link character escaped
    assert "\u2028" not in cell and "\u202e" not in cell


def test_every_rendered_field_is_escaped_even_if_a_bad_entry_got_in(tmp_path, monkeypatch):
    """Defence in depth: with validation switched off, hostile agent name, training mode,
    git commit, dataset hash and date (and reported rows) still render as one inert row each."""
    from tfp_bench.board import entries

    monkeypatch.setattr(entries, "validate_results", lambda doc, **kw: [])  # where entries are read and submitted
    monkeypatch.setattr(leaderboard, "privileged_of", lambda doc: False)
    root = tmp_path / "lb"
    for i, text in enumerate(HOSTILE):
        doc = make_doc(agent=f"a{i}")
        doc["agent"]["name"] = text
        doc["agent"]["config"] = {"train": {"steps": 1000, "mode": text}, "dataset_sha256": text}
        doc["code"]["git_commit"] = text
        doc["created"] = text
        path = root / "state" / "TFP_ObjectSwap-v0" / f"e{i}__adaptive__{i:08d}.json"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(doc))
    (root / "reported.json").write_text(json.dumps({"rows": [
        {"env_id": "TFP/ObjectSwap-v0", "track": "state", "agent": t, "rate": 1.0, "source": t} for t in HOSTILE]}))
    md, html_text = render_markdown(root), render_html(root)
    assert [ln for ln in md.splitlines() if ln.startswith("## ") and ln != "## Failure tags"] == [
        "## TFP/ObjectSwap-v0 — state track"]
    rows = table_rows(md)
    assert len(rows) == 2 * len(HOSTILE) and all(len(r) == 9 for r in rows), rows
    for text in ("<script", "<img", "\n| forged", "\n## TFP/Forged"):
        assert text not in md and text not in html_text
    assert "&lt;script&gt;" in md and "&lt;script&gt;" in html_text


# ------------------------------------------------------------------ committed files that do not validate
@pytest.mark.parametrize("mutate", [
    _set("code.git_commit", 12345), _set_config("train", {"steps": "abc"}), _set("created", 5),
    _set("agent.name", "<script>alert(1)</script>"), lambda d: d.pop("summary"),
], ids=["git_commit-int", "steps-str", "created-int", "script-name", "no-summary"])
def test_bad_committed_entry_is_skipped_with_a_warning(tmp_path, mutate):
    root = tmp_path / "lb"
    submit(put(tmp_path, make_doc(agent="tfp")), root)
    bad = make_doc()
    mutate(bad)
    path = root / "state" / "TFP_ObjectSwap-v0" / "bad__adaptive__00000000.json"
    path.write_text(json.dumps(bad))
    (root / "state" / "TFP_ObjectSwap-v0" / "broken__adaptive__00000000.json").write_text("{")
    with pytest.warns(LeaderboardWarning) as caught:
        md, html_text = render(root)
    messages = [str(w.message) for w in caught]
    assert any("bad__adaptive__00000000.json skipped" in m for m in messages), messages
    assert any("broken__adaptive__00000000.json skipped: (file): cannot read JSON" in m for m in messages)
    assert [r[0] for r in table_rows(md.read_text())] == ["tfp"]
    assert "<script" not in html_text.read_text()


# ------------------------------------------------------------------ replace, collisions, dirty trees
def test_an_existing_entry_is_replaced_only_when_asked(tmp_path):
    root = tmp_path / "lb"
    dest = submit(put(tmp_path, make_doc(80)), root)
    with pytest.raises(SubmissionError) as err:
        submit(put(tmp_path, make_doc(90)), root)
    assert err.value.problems == [f"(entry): {dest} already exists; pass --replace to overwrite it"]
    assert json.loads(dest.read_text())["summary"]["successes"] == 80
    assert submit(put(tmp_path, make_doc(90)), root, replace=True) == dest
    assert json.loads(dest.read_text())["summary"]["successes"] == 90


@pytest.mark.parametrize("first,second", [("a+b", "a_b"), ("pkg.mod:Agent", "pkg.mod_Agent")])
def test_names_that_share_a_file_name_are_refused(tmp_path, first, second):
    root = tmp_path / "lb"
    dest = submit(put(tmp_path, make_doc(agent=first)), root)
    doc = make_doc(60, agent=second)
    doc["agent"]["config"] = make_doc(agent=first)["agent"]["config"]  # same config hash: the same file name
    doc["agent"]["config_hash"] = config_hash(doc["agent"]["config"])
    assert entry_path(doc, root) == dest
    for replace in (False, True):
        with pytest.raises(SubmissionError) as err:
            submit(put(tmp_path, doc), root, replace=replace)
        assert err.value.problems[0].startswith(f"agent.name: {second!r} files as {dest.name}, which holds the "
                                                f"entry of another agent, {first!r}")
    assert json.loads(dest.read_text())["agent"]["name"] == first


def test_a_config_whose_hash_shares_the_file_name_is_refused(tmp_path):
    """File names keep 8 hex digits of the config hash: a config that collides on them (a
    crafted one) cannot replace the other config's entry, not even with replace."""
    root = tmp_path / "lb"
    dest = submit(put(tmp_path, make_doc()), root)
    other = json.loads(dest.read_text())
    other["agent"]["config_hash"] = other["agent"]["config_hash"][:8] + "0" * 56
    dest.write_text(json.dumps(other))
    with pytest.raises(SubmissionError, match="which holds the entry of another config"):
        submit(put(tmp_path, make_doc(90)), root, replace=True)
    assert json.loads(dest.read_text()) == other


def test_dirty_runs_are_refused_unless_allowed_and_then_flagged(tmp_path):
    root = tmp_path / "lb"
    doc = make_doc(code={"package_version": "0.1.0", "git_commit": "cd" * 20, "git_dirty": True})
    with pytest.raises(SubmissionError) as err:
        submit(put(tmp_path, doc), root)
    assert err.value.problems[0].startswith("code.git_dirty: the results were evaluated from a working tree with "
                                            "uncommitted changes")
    assert "--allow-dirty" in err.value.problems[0]
    submit(put(tmp_path, doc), root, allow_dirty=True)
    submit(put(tmp_path, make_doc(50, agent="tfp")), root)
    md, html_text = render_markdown(root), render_html(root)
    rows = {r[0]: r for r in table_rows(md)}
    assert rows["gru"][7] == "cdcdcdcd+dirty" and rows["tfp"][7] == "abababab"
    assert "gru [dirty]" in html_text and "tfp [dirty]" not in html_text


def test_a_run_without_git_is_accepted_with_unknown_commit(tmp_path):
    root = tmp_path / "lb"
    submit(put(tmp_path, make_doc(code={"package_version": None, "git_commit": None, "git_dirty": None})), root)
    assert table_rows(render_markdown(root))[0][7] == "?"


# ------------------------------------------------------------------ privilege from the agent
def test_privilege_comes_from_the_agent(tmp_path):
    oracle = make_doc(100, agent="oracle", privileged=True)
    assert privileged_of(oracle) is True
    oracle["agent"]["privileged"] = False
    assert privileged_of(oracle) is True  # the file's say-so does not count where the agent resolves
    assert "agent.privileged: the agent 'oracle' is privileged, the file says false" in validate_results(oracle)
    gru = make_doc(privileged=True)
    assert privileged_of(gru) is False
    assert "agent.privileged: the agent 'gru' is not privileged, the file says true" in validate_results(gru)
    module_oracle = make_doc(100, agent="tfp_bench.agents.scripted:OracleAgent")
    assert "agent.privileged: the agent 'tfp_bench.agents.scripted:OracleAgent' is privileged, the file says false" \
        in validate_results(module_oracle)
    assert privileged_of(make_doc(agent="tests.plugin_agent:HoldHomeAgent", privileged=False)) is False
    # an agent that does not resolve here (not installed): the file's field, which must be a real boolean
    assert privileged_of(make_doc(agent="elsewhere-agent", privileged=True)) is True
    assert privileged_of(make_doc(agent="elsewhere-agent", privileged=False)) is False
    assert validate_results(make_doc(agent="elsewhere-agent", privileged=True)) == []
    assert privileged_of({"agent": {"name": ["x"], "privileged": "yes"}}) is False  # never raises


def test_rendering_labels_rows_by_the_agent(tmp_path, monkeypatch):
    root = tmp_path / "lb"
    submit(put(tmp_path, make_doc(100, agent="oracle", privileged=True)), root)
    submit(put(tmp_path, make_doc(50)), root)
    names = [r[0] for r in table_rows(render_markdown(root))]
    assert names == ["oracle (privileged reference)", "gru"]
    monkeypatch.setattr(leaderboard, "privileged_of", lambda doc: doc["agent"]["name"] == "gru")
    assert [r[0] for r in table_rows(render_markdown(root))] == ["oracle", "gru (privileged reference)"]


# ------------------------------------------------------------------ verified marks
def _record(path, **kw):
    return {"file_sha256": hashlib.sha256(path.read_bytes()).hexdigest(), "verified": "2026-12-14",
            "commit": "0123456789abcdef" * 2 + "01234567",
            "checks": {"replay": {"episodes": 2, "of": 100}, "fresh": {"episodes": 3, "successes": 2, "p_value": 0.5}},
            **kw}


def _evidence(replayed=2, fresh=(True, True, False)):
    return {"replay": {"seeds": list(range(replayed)), "records": [{"success": True}] * replayed, "mismatches": {}},
            "fresh": {"seeds": [2**31 + i for i in range(len(fresh))], "records": [{"success": f} for f in fresh]}}


def test_verified_marks_show_while_the_entry_and_its_evidence_are_unchanged(tmp_path):
    root = tmp_path / "lb"
    dest = submit(put(tmp_path, make_doc(80)), root)
    submit(put(tmp_path, make_doc(40, agent="tfp")), root)
    written = write_mark(root, "state/TFP_ObjectSwap-v0/" + dest.name, _record(dest), _evidence())
    assert written == root / "verified.json" and not list(root.glob(".verified.json.*"))  # atomic: no temp left
    key = dest.relative_to(root).as_posix()
    mark = json.loads(written.read_text())["entries"][key]
    assert mark["evidence"] == f"verification/{key}" and (root / mark["evidence"]).is_file()
    assert load_marks(root) == ({key: mark}, {})
    shown = "verified 2026-12-14 @ 01234567: replay 2/100, fresh 2/3"
    rows = {r[0]: r for r in table_rows(render_markdown(root))}
    assert rows["gru"][8] == shown and rows["tfp"][8] == "-"
    assert f"[{shown}]" in render_html(root)
    # an absolute path and a second record keep the first
    write_mark(root, root / "state/TFP_ObjectSwap-v0" / dest.name, _record(dest, commit=None), _evidence())
    assert {r[0]: r for r in table_rows(render_markdown(root))}["gru"][8].startswith("verified 2026-12-14 @ ?:")
    # a re-run from a retrained checkpoint says so; one from the recorded file does not
    for found_by, extra in (("recipe", ", retrained"), ("weights", ", retrained"), ("file", "")):
        write_mark(root, dest, _record(dest, checkpoint=found_by), _evidence())
        assert {r[0]: r for r in table_rows(render_markdown(root))}["gru"][8] == shown + extra
    # the entry's bytes change: the mark is refused
    submit(put(tmp_path, make_doc(81)), root, replace=True)
    with pytest.warns(LeaderboardWarning, match="the entry changed since it was verified"):
        assert {r[0]: r for r in table_rows(render_markdown(root))}["gru"][8] == "-"


def test_write_mark_refuses_marks_the_evidence_does_not_back(tmp_path):
    root = tmp_path / "lb"
    dest = submit(put(tmp_path, make_doc()), root)
    with pytest.raises(ValueError, match="file_sha256 .* is not the sha256 of state/TFP_ObjectSwap-v0/"):
        write_mark(root, dest, _record(dest, file_sha256="0" * 64), _evidence())
    with pytest.raises(ValueError, match=r"verified: expected an ISO 8601 date .*, got 'soon'"):
        write_mark(root, dest, _record(dest, verified="soon"), _evidence())
    with pytest.raises(ValueError, match="checkpoint: expected one of file, weights, recipe, got 'guessed'"):
        write_mark(root, dest, _record(dest, checkpoint="guessed"), _evidence())
    with pytest.raises(ValueError, match="does not hold 2 identical replayed episodes"):
        write_mark(root, dest, _record(dest), _evidence(replayed=1))
    with pytest.raises(ValueError, match="does not hold the fresh-seed episodes the mark counts"):
        write_mark(root, dest, _record(dest), _evidence(fresh=(True, True, True)))
    with pytest.raises(ValueError, match=r"checks.fresh: expected .*p_value' >= 0.01"):
        write_mark(root, dest, _record(dest, checks={"replay": {"episodes": 2, "of": 100},
                                                     "fresh": {"episodes": 3, "successes": 2, "p_value": 0.001}}),
                   _evidence())
    with pytest.raises(ValueError, match="expected an entry file under"):
        write_mark(root, tmp_path / "elsewhere.json", _record(dest), _evidence())
    with pytest.raises(ValueError, match="expected an entry file under"):
        write_mark(root, "../results.json", _record(dest), _evidence())
    (root / "verified.json").write_text("{not json")
    with pytest.raises(ValueError, match="not overwritten"):  # an unreadable file is not overwritten
        write_mark(root, dest, _record(dest), _evidence())
    assert (root / "verified.json").read_text() == "{not json"


def test_marks_that_do_not_stand_are_refused_and_the_tables_still_render(tmp_path):
    root = tmp_path / "lb"
    dest = submit(put(tmp_path, make_doc()), root)
    key = "state/TFP_ObjectSwap-v0/" + dest.name
    assert load_marks(root) == ({}, {})  # no file: no marks, nothing refused
    for text in ("{not json", '["entries"]', '{"entries": 3}'):
        (root / "verified.json").write_text(text)
        assert load_marks(root)[0] == {} and list(load_marks(root)[1]) == ["verified.json"]
        with pytest.warns(LeaderboardWarning):
            assert table_rows(render_markdown(root))[0][8] == "-"  # the tables still render
        with pytest.raises(ValueError, match="not overwritten"):
            write_mark(root, dest, _record(dest), _evidence())
    (root / "verified.json").unlink()
    write_mark(root, dest, _record(dest), _evidence())
    doc = json.loads((root / "verified.json").read_text())
    doc["entries"]["other.json"] = {"file_sha256": 5}
    doc["entries"]["state/TFP_ObjectSwap-v0/nope.json"] = doc["entries"][key]
    (root / "verified.json").write_text(json.dumps(doc))
    marks, refused = load_marks(root)
    assert list(marks) == [key] and refused["state/TFP_ObjectSwap-v0/nope.json"] == "no such entry"
    assert refused["other.json"].startswith("file_sha256: expected 64 hex digits")
    evidence = root / doc["entries"][key]["evidence"]
    evidence.write_text(evidence.read_text().replace('"success": false', '"success": true'))
    assert "does not have the recorded sha256" in load_marks(root)[1][key]


def _perturbed(doc: dict, name: str) -> dict:
    dim, level = name.split(":")
    doc = json.loads(json.dumps(doc))
    doc["perturbation"] = name
    for e in doc["episodes"]:
        e["perturbation"] = {"dim": dim, "level": int(level), "magnitude": 0.1 * int(level)}
    return doc


def test_perturbed_entries_sit_apart_and_render_the_robustness_view(tmp_path):
    from tfp_bench.board.robustness import robustness

    root = tmp_path / "lb"
    submit(put(tmp_path, make_doc(80)), root)
    for name, wins in (("noise:1", 70), ("noise:5", 40), ("light:3", 60)):
        dest = submit(put(tmp_path, _perturbed(make_doc(wins), name), f"{name}.json"), root)
        assert dest.parent.name == "perturbed"
    assert len(load_entries(root)) == 1   # the clean table holds the clean entry only
    (agent,) = robustness(root)[("state", "TFP/ObjectSwap-v0")]
    assert agent.clean == (80, 100) and agent.pooled() == (170, 300) and agent.pooled("noise") == (110, 200)
    assert agent.mean_over_dimensions() == pytest.approx((55.0 + 60.0) / 2)
    md = leaderboard.render_markdown(root)
    assert "# Robustness" in md and "| 57.5 | 22.5 |" in md
    rows = [r for r in table_rows(md) if len(r) > 1 and r[1] == "noise"]
    assert rows and rows[0][2].startswith("70.0 [") and rows[0][4].startswith("40.0 [")
    # a sweep condition needs 20 episodes, not the protocol's 100
    dest = submit(put(tmp_path, _perturbed(make_doc(10, n=20), "camera:2"), "c2.json"), root)
    assert dest.parent.name == "perturbed"
    with pytest.raises(SubmissionError, match="at least 20"):
        submit(put(tmp_path, _perturbed(make_doc(5, n=10), "camera:3"), "c3.json"), root)
    # a results file whose episodes were drawn under another condition is refused
    bad = _perturbed(make_doc(50), "noise:2")
    bad["episodes"][3]["perturbation"]["level"] = 3
    with pytest.raises(SubmissionError, match="perturbation"):
        submit(put(tmp_path, bad, "bad.json"), root)


# ------------------------------------------------------------------ the README's results block
def _readme_board(tmp_path):
    """A leaderboard (gru 80, reactive 20 on the same recipe, oracle 100) under tmp_path/leaderboards."""
    root = tmp_path / "leaderboards"
    for agent, k, priv in (("gru", 80, False), ("reactive", 20, False), ("oracle", 100, True)):
        submit(put(tmp_path, make_doc(successes=k, agent=agent, privileged=priv), f"{agent}.json"), root)
    return root


def test_headline_table_is_best_memory_vs_reactive_vs_oracle(tmp_path):
    root = _readme_board(tmp_path)
    (root / "tasks").mkdir()
    (root / "tasks" / "ObjectSwap-v0.md").write_text("# page\n")
    lines = leaderboard.render_headline(root).splitlines()
    assert lines[0].startswith("| task | track | best memory agent")
    assert len(lines) == 3
    row = lines[2]
    assert row.startswith("| [`TFP/ObjectSwap-v0`](leaderboards/tasks/ObjectSwap-v0.md) | state | gru 80.0 [")
    assert "| 20.0 [" in row and "| 100.0 [" in row
    assert leaderboard.task_page("TFP/LIBERO-Goal-v0") == "tasks/LIBERO.md"


def test_render_rewrites_only_the_readme_block_beside_the_folder(tmp_path):
    root = _readme_board(tmp_path)
    readme = tmp_path / "README.md"
    before, after = "# title\n\nintro\n", "\nafter the block\n"
    readme.write_text(before + leaderboard.README_START + "\nstale\n" + leaderboard.README_END + after)
    render(root)
    text = readme.read_text()
    assert text == (before + leaderboard.README_START + "\n" + leaderboard.render_headline(root) + "\n"
                    + leaderboard.README_END + after)
    render(root)
    assert readme.read_text() == text      # idempotent


@pytest.mark.parametrize("content", [None, "# no markers here\n", f"only the end\n{leaderboard.README_END}\n",
                                     f"{leaderboard.README_END}\nreversed\n{leaderboard.README_START}\n"])
def test_a_readme_without_both_markers_is_left_alone(tmp_path, content):
    root = _readme_board(tmp_path)
    readme = tmp_path / "README.md"
    if content is not None:
        readme.write_text(content)
    assert leaderboard.update_readme(readme, root) is False
    render(root)
    assert readme.read_text() == content if content is not None else not readme.exists()
