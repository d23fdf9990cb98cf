"""``tfp-bench verify``: a results file is checked by re-running its seeds with its agent."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from typer.testing import CliRunner

from tfp_bench.cli import app
from tfp_bench.harness.results import config_hash
from tfp_bench.board.replay import VerificationError, draw_seeds, load_document, verify

REPO = Path(__file__).resolve().parents[1]
SWAP = REPO / "leaderboards/state/TFP_ObjectSwap-v0"
RANDOM_ENTRY = SWAP / "random__adaptive__44136fa3.json"
ORACLE_ENTRY = SWAP / "oracle__adaptive__44136fa3.json"
runner = CliRunner()


def _flat(output: str) -> str:
    return " ".join(output.split())


def test_draw_seeds_is_a_seeded_subset():
    seeds = list(range(1_000_000, 1_000_100))
    a = draw_seeds(seeds, 5, 7)
    assert a == draw_seeds(seeds, 5, 7) and len(set(a)) == 5 and set(a) <= set(seeds)
    assert a != draw_seeds(seeds, 5, 8)
    assert draw_seeds(seeds[:3], 5, 0) == seeds[:3]
    with pytest.raises(ValueError, match="must be >= 1, got 0"):
        draw_seeds(seeds, 0, 0)


def test_a_genuine_entry_verifies_and_is_marked_with_its_evidence(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    entry = tmp_path / "leaderboards/state/TFP_ObjectSwap-v0" / RANDOM_ENTRY.name
    entry.parent.mkdir(parents=True)
    shutil.copy(RANDOM_ENTRY, entry)
    r = runner.invoke(app, ["verify", str(entry), "--episodes", "2", "--draw-seed", "3", "--fresh", "2"])
    assert r.exit_code == 0, r.output
    flat = _flat(r.output)
    assert "replay: 2 of 100 episodes identical" in flat and "fresh: 0/2 on fresh seeds vs the entry's 0/100" in flat
    key = "state/TFP_ObjectSwap-v0/" + RANDOM_ENTRY.name
    mark = json.loads((tmp_path / "leaderboards/verified.json").read_text())["entries"][key]
    assert mark["checks"]["replay"] == {"episodes": 2, "of": 100}
    assert mark["checks"]["fresh"]["episodes"] == 2 and mark["checks"]["fresh"]["successes"] == 0
    evidence = json.loads((tmp_path / "leaderboards" / mark["evidence"]).read_text())
    assert evidence["replay"]["seeds"] == draw_seeds(list(range(1_000_000, 1_000_100)), 2, 3)
    assert all(s >= 2**31 for s in evidence["fresh"]["seeds"]) and len(evidence["fresh"]["records"]) == 2
    # the rendered tables carry the new mark at once (they are checked against the entries)
    board = (tmp_path / "leaderboards/LEADERBOARD.md").read_text()
    assert f"verified {mark['verified']}" in board and "replay 2/100, fresh 0/2" in board
    assert runner.invoke(app, ["leaderboard"]).exit_code == 0


def test_a_relabelled_file_is_caught(tmp_path):
    """The oracle's 100/100 relabelled as ``random``: same (empty) config, not privileged by
    the file's say-so; re-running shows the episodes are not random's."""
    doc = json.loads(ORACLE_ENTRY.read_text())
    doc["agent"].update(name="random", privileged=False)
    path = tmp_path / "forged.json"
    path.write_text(json.dumps(doc))
    seed = doc["seeds"][0]
    r = runner.invoke(app, ["verify", str(path), "--seeds", str(seed), "--fresh", "0"])
    assert r.exit_code == 1, r.output
    flat = _flat(r.output)
    assert f"seed {seed}:" in flat and "success recorded True, re-run False" in flat


def test_a_learned_agent_without_its_checkpoint_cannot_pass():
    doc = load_document(ORACLE_ENTRY)
    doc["agent"].update(name="tfp", privileged=False)
    with pytest.raises(VerificationError, match="agent 'tfp' loads a checkpoint, but the file records none"):
        verify(doc, doc["seeds"][:1])
    doc["agent"]["checkpoint_sha256"] = "ab" * 32
    with pytest.raises(VerificationError, match=r"checkpoint \(sha256 abababababab...\) is not among"):
        verify(doc, doc["seeds"][:1], [])


def test_privileged_and_config_must_be_the_agents():
    doc = load_document(ORACLE_ENTRY)
    doc["agent"]["privileged"] = False
    with pytest.raises(VerificationError, match="agent 'oracle' is privileged, the file says privileged: False"):
        verify(doc, doc["seeds"][:1])
    doc = load_document(ORACLE_ENTRY)
    doc["agent"]["config"] = {"made": "up"}
    doc["agent"]["config_hash"] = config_hash(doc["agent"]["config"])
    with pytest.raises(VerificationError, match="not the agent that produced it"):
        verify(doc, doc["seeds"][:1])


def test_one_tampered_episode_is_named(tmp_path):
    doc = json.loads(RANDOM_ENTRY.read_text())
    seed = doc["episodes"][4]["seed"]
    doc["episodes"][4]["queries"] += 1
    path = tmp_path / "tampered.json"
    path.write_text(json.dumps(doc))
    r = runner.invoke(app, ["verify", str(path), "--seeds", f"{doc['seeds'][0]},{seed}", "--fresh", "0"])
    assert r.exit_code == 1, r.output
    flat = _flat(r.output)
    assert "1 of 2 replayed episodes differ" in flat and f"seed {seed}: queries recorded" in flat
    r = runner.invoke(app, ["verify", str(path), "--seeds", "5"])
    assert r.exit_code == 2 and "seeds [5] are not in the file" in _flat(r.output)
