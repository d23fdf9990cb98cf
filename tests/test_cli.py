"""The command line, driven in-process."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from tfp_bench.cli import app

runner = CliRunner()


def test_list_shows_envs_agents_schedules():
    r = runner.invoke(app, ["list"])
    assert r.exit_code == 0
    for word in ("TFP/ObjectSwap-v0", "TFP/CountingPickPlace-v0", "oracle", "random", "jitter"):
        assert word in r.output


def test_eval_writes_results_and_submit_rejects_short_runs(tmp_path):
    out = tmp_path / "run"
    r = runner.invoke(app, ["eval", "--agent", "oracle", "--episodes", "2", "--out", str(out)])
    assert r.exit_code == 0, r.output
    doc = json.loads((out / "results.json").read_text())
    assert doc["summary"]["successes"] == 2
    # not a terminal: progress comes as plain lines, one per episode here, not one bar at the end
    assert "eval oracle on TFP/ObjectSwap-v0 1/2" in r.output
    assert "eval oracle on TFP/ObjectSwap-v0 2/2" in r.output
    r = runner.invoke(app, ["submit", str(out / "results.json"), "--root", str(tmp_path / "lb")])
    assert r.exit_code == 1
    assert "seeds: 2 episodes, the protocol needs at least 100" in r.output


def test_unknown_agent_and_schedule_are_clear_errors():
    r = runner.invoke(app, ["eval", "--agent", "nope", "--episodes", "1"])
    assert r.exit_code == 2 and "unknown agent 'nope'; valid agents:" in r.output
    r = runner.invoke(app, ["eval", "--agent", "random", "--schedule", "often"])
    assert r.exit_code == 2 and "unknown schedule 'often'; valid schedules:" in r.output


def test_collect(tmp_path):
    r = runner.invoke(app, ["collect", "--env", "TFP/ObjectSwap-v0", "--episodes", "1", "--out", str(tmp_path / "d")])
    assert r.exit_code == 0, r.output
    assert "expert success 1/1" in r.output


def test_unknown_budget_is_a_clear_error_before_any_work(tmp_path):
    r = runner.invoke(app, ["train", "--agent", "tfp", "--budget", "huge", "--out", str(tmp_path / "ck.pt")])
    assert r.exit_code == 2 and "unknown budget 'huge'; valid: quick, full, large" in r.output
    assert not (tmp_path / "ck.pt").exists()


def test_a_stale_run_folder_is_set_aside_not_lost(tmp_path):
    from tfp_bench.cli import _set_aside

    run = tmp_path / "tfp__TFP_ObjectSwap-v0__state__adaptive"
    for n in (1, 2):
        (run / "episodes").mkdir(parents=True)
        (run / "episodes" / "1000000.json").write_text(str(n))
        _set_aside(run)
        assert not run.exists() and (tmp_path / f"{run.name}.prev{n}" / "episodes" / "1000000.json").read_text() == str(n)
    _set_aside(run)  # nothing there: nothing to do


def test_budget_mismatch_names_steps_and_dataset():
    from tfp_bench.budgets import budget_mismatch, get_budget

    ck = {"train_config": {"steps": 40000}, "dataset_sha256": "1c53506d7a29" + "0" * 52}
    assert budget_mismatch(ck, "large", None) is None
    assert budget_mismatch(ck, "large", ck["dataset_sha256"]) is None
    assert "on dataset 1c53506d7a29, not with budget 'large'" in budget_mismatch(ck, "large", "ff" * 32)
    assert budget_mismatch(ck, "full", None).startswith("was trained for 40000 steps")
    assert get_budget("large").describe() == "300 demos, 40000 steps"
    with pytest.raises(ValueError, match="unknown budget 'huge'; valid: quick, full, large"):
        get_budget("huge")
