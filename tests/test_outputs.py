"""Where the command line writes (one rule: under the working directory, or ``--outputs``),
and the bad command-line input that must fail before any work starts."""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from tfp_bench.cli import app

REPO = Path(__file__).resolve().parents[1]
RANDOM_ENTRY = REPO / "leaderboards/state/TFP_ObjectSwap-v0/random__adaptive__44136fa3.json"
runner = CliRunner()


def _flat(output: str) -> str:
    return " ".join(output.split())


def test_outputs_go_under_the_working_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    before = sorted(p.name for p in (REPO / "leaderboards").iterdir())
    r = runner.invoke(app, ["eval", "--agent", "random", "--env", "TFP/ObjectSwap-v0", "--episodes", "1"])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "runs" / "random__TFP_ObjectSwap-v0__state__adaptive" / "results.json").exists()
    r = runner.invoke(app, ["submit", str(RANDOM_ENTRY)])
    assert r.exit_code == 1 and "--allow-dirty" in r.output  # it was evaluated from a modified tree
    r = runner.invoke(app, ["submit", str(RANDOM_ENTRY), "--allow-dirty"])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "leaderboards/state/TFP_ObjectSwap-v0" / RANDOM_ENTRY.name).exists()
    assert (tmp_path / "leaderboards/LEADERBOARD.md").exists()
    r = runner.invoke(app, ["leaderboard"])
    assert r.exit_code == 0, r.output
    assert sorted(p.name for p in (REPO / "leaderboards").iterdir()) == before  # the package's folder untouched


def test_one_flag_moves_every_output(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    r = runner.invoke(app, ["--outputs", str(tmp_path / "elsewhere"), "eval", "--agent", "random", "--env", "TFP/ObjectSwap-v0", "--episodes", "1"])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "elsewhere/runs/random__TFP_ObjectSwap-v0__state__adaptive/results.json").exists()
    assert not (tmp_path / "runs").exists()
    r = runner.invoke(app, ["--outputs", str(tmp_path / "elsewhere"), "submit", str(RANDOM_ENTRY), "--allow-dirty"])
    assert r.exit_code == 0 and (tmp_path / "elsewhere/leaderboards/state").is_dir()


def test_leaderboard_root_that_is_missing_or_a_file(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    r = runner.invoke(app, ["leaderboard"])
    assert r.exit_code == 2 and "no leaderboard folder at leaderboards" in _flat(r.output)
    (tmp_path / "f").write_text("x")
    r = runner.invoke(app, ["leaderboard", "--root", "f"])
    assert r.exit_code == 2 and "leaderboard folder f is a file" in _flat(r.output)
    r = runner.invoke(app, ["submit", str(RANDOM_ENTRY), "--root", "f"])
    assert r.exit_code == 2 and "is a file" in r.output


@pytest.mark.parametrize("out", ["f", "f/run"])
def test_out_at_or_under_a_file_fails_before_any_episode(out, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "f").write_text("x")
    r = runner.invoke(app, ["eval", "--agent", "random", "--episodes", "1", "--out", out])
    assert r.exit_code == 2 and "--out: f is a file, not a folder" in _flat(r.output)
    assert (tmp_path / "f").read_text() == "x"
    r = runner.invoke(app, ["collect", "--episodes", "1", "--out", out])
    assert r.exit_code == 2 and "is a file" in r.output


@pytest.mark.parametrize("argv,message", [
    (["eval", "--agent", "tests.plugin_agent:NotAnAgent", "--episodes", "1"],
     "'tests.plugin_agent:NotAnAgent' names NotAnAgent, which is not a subclass of tfp_bench.agents.base.Agent"),
    (["eval", "--agent", "tests.plugin_agent:SideEffectAgent", "--episodes", "1"],
     "names SideEffectAgent, which is not a subclass"),
    (["eval", "--agent", "oracle", "--checkpoint", "x.pt", "--episodes", "1"],
     "--checkpoint given, but agent 'oracle' loads no checkpoint"),
    (["eval", "--agent", "random", "--budget", "large", "--episodes", "1"],
     "--budget/--train-seed given, but agent 'random' is not a built-in learned agent"),
    (["run", "--agent", "oracle", "--budget", "quick", "--episodes", "1"],
     "--budget/--train-seed given, but agent 'oracle' is not a built-in learned agent"),
    (["train", "--agent", "tfp", "--out", "f"], None),
])
def test_cli_arguments_an_agent_cannot_use_are_errors(argv, message, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("TFP_TEST_MARKER", str(tmp_path / "constructed"))
    (tmp_path / "f").mkdir()
    r = runner.invoke(app, argv)
    assert r.exit_code == 2, r.output
    if message:
        assert message in _flat(r.output)
    else:
        assert "--out: f is a folder" in _flat(r.output)
    assert not (tmp_path / "constructed").exists()  # the class was never called
    assert not (tmp_path / "runs").exists() and not (tmp_path / "data").exists()
