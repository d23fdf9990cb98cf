"""Submission validation, the leaderboard files, and the rendered tables."""

from __future__ import annotations

import json

import pytest

from tfp_bench.executor import ExecutorConfig
from tfp_bench.leaderboard import SubmissionError, render, submit
from tfp_bench.protocol import test_seeds as eval_seeds
from tfp_bench.results import build_results, config_hash
from tfp_bench.validation import validate_results


def make_doc(successes: int = 80, n: int = 100, agent: str = "gru") -> dict:
    seeds = eval_seeds(n)
    eps = [{"seed": s, "success": i < successes, "steps": 450, "queries": 48, "dt_mean": 0.47,
            "dt_std": 0.08, "dt_cv": 0.17, "failure_tag": None if i < successes else "Repeat"}
           for i, s in enumerate(seeds)]
    return build_results(env_id="TFP/ObjectSwap-v0", max_episode_steps=450, track="state", agent_name=agent,
                         agent_config={"memory": agent, "d_h": 256}, checkpoint=None, privileged=False,
                         executor_params=ExecutorConfig().to_dict(), control_dt=0.05, seeds=seeds, episodes=eps)


def test_good_file_is_accepted_and_rendered(tmp_path):
    doc = make_doc()
    path = tmp_path / "results.json"
    path.write_text(json.dumps(doc))
    dest = submit(path, tmp_path / "lb")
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
    assert html.count("<svg") == 1 and "class='rep'" in html and "class='run'" in html


def test_only_track_folders_are_entries(tmp_path):
    """Files kept beside the entries (diagnostics/<topic>/...) never reach the tables."""
    from tfp_bench.leaderboard import load_entries

    lb = tmp_path / "lb"
    submit_path = tmp_path / "results.json"
    submit_path.write_text(json.dumps(make_doc(80)))
    submit(submit_path, lb)
    side = lb / "diagnostics" / "old_layout"
    side.mkdir(parents=True)
    (side / "tfp_large.json").write_text(json.dumps(make_doc(6, agent="tfp")))
    assert [d["agent"]["name"] for d in load_entries(lb)] == ["gru"]
    assert "| tfp |" not in render(lb)[0].read_text()


def test_training_label_tells_budgets_apart(tmp_path):
    from tfp_bench.leaderboard import training_label

    sha = "1c53506d7a29515090d4ba38419eae982bd8e46b7903dabb5774b8f0a03e799d"
    assert training_label({"train": {"steps": 40000, "mode": "eatb"}, "dataset_sha256": sha}) == "40k steps, data 1c53506d"
    assert training_label({"train": {"steps": 6500, "mode": "shuffled"}}) == "6500 steps (shuffled)"
    assert training_label({"memory": "gru"}) == "-"
    root = tmp_path / "lb"
    for steps, successes in ((20000, 6), (40000, 23)):
        doc = make_doc(successes=successes, agent="tfp")
        doc["agent"]["config"] = {"train": {"steps": steps, "mode": "eatb"}, "dataset_sha256": sha}
        doc["agent"]["config_hash"] = config_hash(doc["agent"]["config"])
        path = tmp_path / f"r{steps}.json"
        path.write_text(json.dumps(doc))
        submit(path, root)
    md = render(root)[0].read_text()
    assert "| tfp | 23.0 | [15.8, 32.2] | 100 | adaptive | 40k steps, data 1c53506d |" in md
    assert "| tfp | 6.0 | [2.8, 12.5] | 100 | adaptive | 20k steps, data 1c53506d |" in md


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
])
def test_bad_files_are_rejected_with_field_paths(mutate, expected):
    doc = make_doc()
    mutate(doc)
    problems = validate_results(doc)
    assert any(p.startswith(expected) for p in problems), problems


def test_too_few_episodes_and_every_problem_is_listed(tmp_path):
    doc = make_doc(successes=8, n=10)
    doc["track"] = "depth"
    path = tmp_path / "r.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(SubmissionError) as err:
        submit(path, tmp_path / "lb")
    assert "seeds: 10 episodes, the protocol needs at least 100" in err.value.problems
    assert any(p.startswith("track:") for p in err.value.problems)
    assert not (tmp_path / "lb").exists()


def test_unreadable_file_is_rejected(tmp_path):
    path = tmp_path / "r.json"
    path.write_text("{")
    with pytest.raises(SubmissionError, match=r"cannot read JSON"):
        submit(path, tmp_path)
