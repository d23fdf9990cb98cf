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
    (["eval", "--agent", "tfp_bench.agents.base:Agent", "--episodes", "1"],
     "names Agent, an abstract class: it does not implement act, reset"),
    (["eval", "--agent", "random", "--episodes", "1", "--out", "/proc/tfp-bench-x"],
     "--out: cannot create the folder /proc/tfp-bench-x"),
    (["eval", "--agent", "random", "--episodes", "1000000000000"], "less than or equal to 10000"),
    (["eval", "--agent", "random", "--episodes", "1", "--perturb", "camera:\u00b3"],
     "perturbation level must be an integer 1-5, got '\u00b3'"),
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


# ------------------------------------------------------------- outputs never destroy
@pytest.mark.mujoco
def test_collect_never_deletes_a_folder_it_did_not_make_and_replaces_its_own_only_when_asked(tmp_path,
                                                                                              monkeypatch):
    monkeypatch.chdir(tmp_path)
    notes = tmp_path / "notes"
    notes.mkdir()
    (notes / "todo.txt").write_text("mine")
    (tmp_path / "notes.partial").mkdir()
    (tmp_path / "notes.partial" / "draft.txt").write_text("also mine")
    argv = ["collect", "--env", "TFP/OccludedIntercept-v0", "--episodes", "1", "--out"]
    for extra in ([], ["--replace"]):
        r = runner.invoke(app, [*argv, "notes", *extra])
        assert r.exit_code == 2 and "is not a tfp-bench dataset" in _flat(r.output), r.output
    assert (notes / "todo.txt").read_text() == "mine"
    assert (tmp_path / "notes.partial" / "draft.txt").read_text() == "also mine"
    r = runner.invoke(app, [*argv, "demos"])
    assert r.exit_code == 0, r.output
    sha = (tmp_path / "demos" / "meta.json").read_text()
    r = runner.invoke(app, [*argv, "demos"])
    assert r.exit_code == 2 and "--replace" in _flat(r.output)
    assert (tmp_path / "demos" / "meta.json").read_text() == sha
    r = runner.invoke(app, [*argv, "demos", "--replace"])
    assert r.exit_code == 0, r.output
    (tmp_path / "demos.partial").mkdir()
    (tmp_path / "demos.partial" / "draft.txt").write_text("not the tool's")
    r = runner.invoke(app, [*argv, "demos", "--replace"])
    assert r.exit_code == 2 and "not a partial tfp-bench dataset" in _flat(r.output), r.output
    assert (tmp_path / "demos.partial" / "draft.txt").exists() and (tmp_path / "demos" / "meta.json").exists()


def test_a_checkpoint_path_holding_another_file_is_never_written_and_a_checkpoint_only_with_replace(tmp_path):
    import torch

    from tfp_bench.agents.checkpoint import FORMAT, claim_checkpoint, is_checkpoint

    precious = tmp_path / "precious.pt"
    precious.write_bytes(b"my thesis")
    for replace in (False, True):
        with pytest.raises(ValueError, match="is not a tfp-bench checkpoint"):
            claim_checkpoint(precious, replace)
    assert precious.read_bytes() == b"my thesis"
    ours = tmp_path / "ours.pt"
    torch.save({"format": FORMAT, "state_dict": {}}, ours)
    assert is_checkpoint(ours) and not is_checkpoint(precious) and not is_checkpoint(tmp_path)
    with pytest.raises(ValueError, match="--replace"):
        claim_checkpoint(ours)
    assert claim_checkpoint(ours, replace=True) == ours
    assert claim_checkpoint(tmp_path / "new.pt") == tmp_path / "new.pt"
    with pytest.raises(ValueError, match="is a folder"):
        claim_checkpoint(tmp_path)


def test_train_refuses_an_unrelated_file_before_collecting_or_training(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    precious = tmp_path / "precious.pt"
    precious.write_bytes(b"my thesis")
    r = runner.invoke(app, ["train", "--agent", "tfp", "--env", "TFP/ObjectSwap-v0", "--out", "precious.pt",
                            "--replace"])
    assert r.exit_code == 2 and "is not a tfp-bench checkpoint" in _flat(r.output), r.output
    assert precious.read_bytes() == b"my thesis" and not (tmp_path / "data").exists()
