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
    r = runner.invoke(app, ["eval", "--agent", "oracle", "--env", "TFP/ObjectSwap-v0", "--episodes", "2", "--out", str(out)])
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
    assert r.exit_code == 2 and "unknown budget 'huge'; valid: quick, standard, long, large" in r.output
    assert not (tmp_path / "ck.pt").exists()


def test_a_stale_run_folder_is_set_aside_not_lost(tmp_path):
    from tfp_bench.pipeline.steps import set_aside

    run = tmp_path / "tfp__TFP_ObjectSwap-v0__state__adaptive"
    for n in (1, 2):
        (run / "episodes").mkdir(parents=True)
        (run / "episodes" / "1000000.json").write_text(str(n))
        set_aside(run)
        assert not run.exists() and (tmp_path / f"{run.name}.prev{n}" / "episodes" / "1000000.json").read_text() == str(n)
    set_aside(run)  # nothing there: nothing to do


def test_budgets_and_checkpoint_names():
    from tfp_bench.core.budgets import budget_label, get_budget
    from tfp_bench.agents.checkpoint import default_path

    assert get_budget("large").describe() == "300 demos, 40000 steps"
    with pytest.raises(ValueError, match="unknown budget 'huge'; valid: quick, standard, long, large"):
        get_budget("huge")
    assert budget_label("large", 40000) == "large" and budget_label("large", 5) == "large-5steps"
    names = {default_path(a, "TFP/ObjectSwap-v0", "state", b, s).name
             for a in ("tfp", "gru") for b in ("quick", "large") for s in (0, 1)}
    assert len(names) == 8  # agent, budget and seed each give their own file


def test_list_derives_from_the_tables(monkeypatch):
    from tfp_bench.agents.memory import MEMORIES
    from tfp_bench.cli import console
    from tfp_bench.envs import TASKS

    monkeypatch.setattr(console, "width", 250)  # whole cells, not folded
    r = runner.invoke(app, ["list"])
    assert r.exit_code == 0
    for env_id, spec in TASKS.items():
        assert env_id in r.output and spec.action_kind in r.output
    for name in MEMORIES:  # every memory is an agent, s4d-dt included
        assert f"(memory '{name}')" in r.output


@pytest.mark.parametrize("env_id", ["TFP/ObjectSwap-v0", "TFP/CountingPickPlace-v0"])
def test_describe_prints_the_task_docstring(env_id):
    r = runner.invoke(app, ["describe", env_id])
    assert r.exit_code == 0, r.output
    for section in ("Task Description", "Randomizations", "Success Conditions", "Memory Requirement"):
        assert section in r.output
    assert "450 steps" in r.output


@pytest.mark.parametrize("argv", [["describe", "TFP/Nope-v0"], ["eval", "--agent", "oracle", "--env", "TFP/Nope-v0"],
                                  ["collect", "--env", "TFP/Nope-v0", "--episodes", "1"],
                                  ["train", "--agent", "tfp", "--env", "TFP/Nope-v0"],
                                  ["run", "--agent", "tfp", "--env", "TFP/Nope-v0"]])
def test_unknown_env_id_fails_loudly_everywhere(argv, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    r = runner.invoke(app, argv)
    assert r.exit_code == 2, r.output
    assert "unknown env id 'TFP/Nope-v0'; valid ids: TFP/ObjectSwap-v0" in " ".join(r.output.split())
    assert not any(tmp_path.iterdir())  # failed before any work


def test_unknown_track_for_an_env_is_a_clear_error():
    r = runner.invoke(app, ["eval", "--agent", "oracle", "--env", "TFP/ObjectSwap-v0", "--track", "depth"])
    assert r.exit_code == 2 and "unknown track/obs_mode 'depth' for TFP/ObjectSwap-v0" in r.output


def test_the_defaults_are_the_newcomer_run():
    """`tfp-bench run --agent tfp` with no other flag: OccludedIntercept, the standard
    budget, the adaptive schedule, 100 test episodes (README: what to expect)."""
    from tfp_bench.core.budgets import get_budget
    from tfp_bench.cli.common import DEFAULT_BUDGET, DEFAULT_ENV, EVAL_EPISODES, EXEC

    assert (DEFAULT_ENV, DEFAULT_BUDGET, EXEC.schedule, EVAL_EPISODES) == (
        "TFP/OccludedIntercept-v0", "standard", "adaptive", 100)
    assert (get_budget(DEFAULT_BUDGET).demos, get_budget(DEFAULT_BUDGET).steps) == (200, 10000)


def test_eval_sweeps_perturbations_one_run_folder_each(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    r = runner.invoke(app, ["eval", "--agent", "oracle", "--env", "TFP/ObjectSwap-v1", "--episodes", "1",
                            "--perturb", "language:1,robot:2", "--perturb", "language:1"])
    assert r.exit_code == 0, r.output
    runs = sorted(p.name for p in (tmp_path / "runs").iterdir())
    assert runs == ["oracle__TFP_ObjectSwap-v1__state__adaptive__language-1",
                    "oracle__TFP_ObjectSwap-v1__state__adaptive__robot-2"]
    doc = json.loads((tmp_path / "runs" / runs[1] / "results.json").read_text())
    assert doc["perturbation"] == "robot:2" and doc["episodes"][0]["perturbation"]["dim"] == "robot"


@pytest.mark.parametrize("bad, says", [("fog:1", "camera, robot"), ("noise:9", "1-5"), ("noise", "DIM:LEVEL")])
def test_a_bad_perturb_flag_is_a_clear_error_before_any_work(bad, says, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    r = runner.invoke(app, ["eval", "--agent", "oracle", "--env", "TFP/ObjectSwap-v1", "--perturb", bad])
    assert r.exit_code != 0 and "--perturb" in r.output and says in r.output
    assert not (tmp_path / "runs").exists()
