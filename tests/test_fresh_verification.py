"""Verification that must be earned: agents never see the seed, a full replay compares every
field, fresh seeds catch an agent that recognises published episodes, and a mark stands
only on its evidence."""

from __future__ import annotations

import json
import shutil
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from typer.testing import CliRunner

import tfp_bench  # noqa: F401
from tfp_bench.agents.base import AgentContext
from tfp_bench.agents.registry import names_outside_code
from tfp_bench.board.leaderboard import LeaderboardWarning, render_markdown
from tfp_bench.board.marks import load_marks, rerun_obstacle
from tfp_bench.board.replay import VerificationError, fresh_check, load_document, verify
from tfp_bench.cli import app
from tfp_bench.core import seeds as protocol
from tfp_bench.core.seeds import (AGENT_STREAM, EXPERT_STREAM, SAMPLE_STREAM, EpisodeRng, fresh_seeds, stream)
from tfp_bench.harness.eval_config import EvalConfig
from tfp_bench.harness.evaluation import evaluate
from tfp_bench.harness.results import config_hash
from tfp_bench.harness.executor import ExecutorConfig
from tfp_bench.pipeline.sweep import parse_spec

REPO = Path(__file__).resolve().parents[1]
RANDOM_ENTRY = REPO / "leaderboards/state/TFP_ObjectSwap-v0/random__adaptive__44136fa3.json"
INTERCEPT = "TFP/OccludedIntercept-v0"
runner = CliRunner()


# ------------------------------------------------------------------ the agent's streams
def test_an_agent_gets_the_streams_of_its_seed_but_not_the_seed():
    rng = EpisodeRng.of_episode(1_000_004)
    draw = rng.generator(SAMPLE_STREAM).integers(1 << 30, size=4)
    assert (draw == np.random.default_rng(stream(1_000_004, SAMPLE_STREAM)).integers(1 << 30, size=4)).all()
    assert rng.seed32(SAMPLE_STREAM) == stream(1_000_004, SAMPLE_STREAM).generate_state(1)[0]
    # nothing in the object or its generators holds the seed
    held = [int(w) for words in rng._words.values() for w in words]
    assert 1_000_004 not in held
    seq = rng.generator().bit_generator.seed_seq
    assert 1_000_004 not in np.atleast_1d(getattr(seq, "entropy", None) or []).tolist()
    # the expert's stream only for privileged agents; a salt makes other streams
    with pytest.raises(ValueError, match="stream 7 is not an agent's"):
        rng.generator(EXPERT_STREAM)
    assert EpisodeRng.of_episode(3, privileged=True).generator(EXPERT_STREAM).random() == \
        np.random.default_rng(stream(3, EXPERT_STREAM)).random()
    assert EpisodeRng.of_episode(3, salt=99).seed32() != EpisodeRng.of_episode(3).seed32(AGENT_STREAM)


def test_the_streams_go_over_the_wire_and_bad_ones_are_refused():
    rng = EpisodeRng.of_episode(5, privileged=True)
    wire = json.loads(json.dumps(rng.to_wire()))
    assert str(EXPERT_STREAM) not in wire   # never sent to a served agent
    back = EpisodeRng.from_wire(wire)
    assert back.seed32(SAMPLE_STREAM) == rng.seed32(SAMPLE_STREAM)
    for bad, match in [({}, "non-empty map"), ({"7": [1, 2, 3, 4]}, "unknown stream '7'"),
                       ({"17": [1, 2]}, "must be 4 integers"), ({"17": [1, 2, 3, -1]}, "must be 4 integers"),
                       ({"17": [1, 2, 3, 2**64]}, "must be 4 integers"), (5, "non-empty map")]:
        with pytest.raises(ValueError, match=match):
            EpisodeRng.from_wire(bad)


def test_the_served_protocol_refuses_a_seed():
    from tfp_bench.serving.server import answer
    from tfp_bench.agents.registry import make_agent

    agent = make_agent("random", AgentContext("TFP/ObjectSwap-v0", "state", 10, (-1.0,) * 7, (1.0,) * 7, 0.05))
    with pytest.raises(ValueError, match="a seed is never sent"):
        answer(agent, {"reset": 1_000_000})
    assert answer(agent, {"reset": {"rng": EpisodeRng.of_episode(1).to_wire()}}) == {"ok": True}


def test_fresh_seeds_are_outside_every_published_list():
    seeds = fresh_seeds(50, np.random.default_rng(0))
    assert len(set(seeds)) == 50 and min(seeds) >= 2**31 and max(seeds) < 2**32
    assert not set(seeds) & set(protocol.test_seeds(1000)) and max(protocol.test_seeds(1000)) < 2**31


# ------------------------------------------------------------------ fresh-seed verification
@pytest.mark.mujoco
def test_a_shadow_expert_is_caught_by_fresh_seeds(tmp_path):
    """An agent that recognises the published episodes and runs the expert privately scores
    like the oracle on them; on seeds drawn at verification time it cannot."""
    agent = "tests.shadow_agent:ShadowExpert"
    cfg = EvalConfig(env_id=INTERCEPT, agent=agent, episodes=5, executor=ExecutorConfig())
    doc = evaluate(cfg, tmp_path / "run")
    assert doc["summary"]["successes"] == 5 and not doc["agent"]["privileged"]
    assert verify(doc, doc["seeds"], trust_code=True).ok   # its own episodes replay exactly
    check = fresh_check(doc, 8, np.random.default_rng(1), trust_code=True)
    assert check.successes == 0 and not check.ok and check.p_value < 0.01
    honest = fresh_check(evaluate(EvalConfig(env_id=INTERCEPT, agent="intercept-ref", episodes=5,
                                             executor=ExecutorConfig()), tmp_path / "ref"), 8, np.random.default_rng(1))
    assert honest.ok and honest.successes == 8


def test_code_named_by_a_file_runs_only_with_trust_code(tmp_path):
    doc = load_document(RANDOM_ENTRY)
    doc["agent"]["name"] = "tests.shadow_agent:ShadowExpert"
    with pytest.raises(VerificationError, match="Pass --trust-code"):
        verify(doc, doc["seeds"][:1])
    with pytest.raises(VerificationError, match="Pass --trust-code"):
        fresh_check(doc, 1, np.random.default_rng(0))
    assert names_outside_code("evil.module:Thing") and not names_outside_code("tfp")
    assert not names_outside_code("tfp_bench.agents.scripted:RandomAgent")
    with pytest.raises(ValueError, match="pass --trust-code"):
        parse_spec({"agents": ["tests.plugin_agent:HoldHomeAgent"], "envs": ["TFP/ObjectSwap-v0"]})
    assert parse_spec({"agents": ["tests.plugin_agent:HoldHomeAgent"], "envs": ["TFP/ObjectSwap-v0"]},
                      trust_code=True).agents


@pytest.mark.mujoco
def test_the_full_replay_catches_a_rewritten_dt_field_and_a_flipped_success(tmp_path):
    doc = evaluate(EvalConfig(env_id=INTERCEPT, agent="intercept-ref", episodes=4, executor=ExecutorConfig()),
                   tmp_path / "ref")
    assert verify(doc, doc["seeds"]).ok
    doc["episodes"][1]["dt_std"] = doc["episodes"][1]["dt_std"] * 0.5 + 0.001
    doc["episodes"][3]["success"] = not doc["episodes"][3]["success"]
    report = verify(doc, doc["seeds"])
    s1, s3 = doc["seeds"][1], doc["seeds"][3]
    assert set(report.mismatches) == {s1, s3}
    assert set(report.mismatches[s1]) == {"dt_std"} and "success" in report.mismatches[s3]


# ------------------------------------------------------------------ marks and evidence
def _board(tmp_path: Path) -> tuple[Path, str]:
    root = tmp_path / "leaderboards"
    entry = root / "state/TFP_ObjectSwap-v0" / RANDOM_ENTRY.name
    entry.parent.mkdir(parents=True)
    shutil.copy(RANDOM_ENTRY, entry)
    return root, "state/TFP_ObjectSwap-v0/" + RANDOM_ENTRY.name


def test_a_hand_written_mark_is_refused(tmp_path):
    root, key = _board(tmp_path)
    import hashlib

    sha = hashlib.sha256((root / key).read_bytes()).hexdigest()
    (root / "verified.json").write_text(json.dumps({"entries": {key: {
        "file_sha256": sha, "verified": "2026-12-20", "commit": "abc", "checks": {"replay": {"episodes": 100, "of": 100}},
        "evidence": f"verification/{key}", "evidence_sha256": "0" * 64}}}))
    marks, refused = load_marks(root)
    assert not marks and "cannot be read" in refused[key]
    # an old-style mark (no evidence at all) is refused too
    (root / "verified.json").write_text(json.dumps({"entries": {key: {
        "file_sha256": sha, "verified": "2026-12-20", "commit": "abc", "seeds": [1], "episodes": 1}}}))
    assert "evidence: missing" in load_marks(root)[1][key]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        board = render_markdown(root)
    assert "verified 2026" not in board and any(issubclass(w.category, LeaderboardWarning) for w in caught)


def _verify(root: Path, key: str, seeds: str, fresh: int):
    """``tfp-bench verify`` of the entry ``key`` on ``seeds`` with ``fresh`` fresh seeds."""
    return runner.invoke(app, ["verify", str(root / key), "--seeds", seeds, "--fresh", str(fresh)])


@pytest.mark.mujoco
def test_a_mark_stands_on_its_evidence_only(tmp_path, monkeypatch):
    root, key = _board(tmp_path)
    monkeypatch.chdir(tmp_path)
    r = _verify(root, key, "1000000", 1)
    assert r.exit_code == 0, r.output
    assert list(load_marks(root)[0]) == [key]
    mark = json.loads((root / "verified.json").read_text())["entries"][key]
    evidence = root / mark["evidence"]
    doc = json.loads(evidence.read_text())
    doc["fresh"]["records"][0]["success"] = True   # the evidence edited after the fact
    evidence.write_text(json.dumps(doc))
    assert "sha256" in load_marks(root)[1][key]
    r = runner.invoke(app, ["leaderboard", "--root", str(root)])
    assert r.exit_code == 1 and "refused 1 verified mark" in r.output


@pytest.mark.mujoco
def test_a_spot_check_never_replaces_a_stronger_mark(tmp_path, monkeypatch):
    root, key = _board(tmp_path)
    monkeypatch.chdir(tmp_path)
    r = _verify(root, key, "1000000,1000001", 1)
    assert r.exit_code == 0, r.output
    before = {p: p.read_bytes() for p in (root / "verified.json", root / "verification" / key)}
    r = _verify(root, key, "1000000", 0)
    assert r.exit_code == 0 and "kept the standing mark" in " ".join(r.output.split()), r.output
    assert {p: p.read_bytes() for p in before} == before   # neither the mark nor its evidence touched
    r = _verify(root, key, "1000000,1000001,1000002", 1)
    assert r.exit_code == 0 and "marked verified" in r.output, r.output
    assert load_marks(root)[0][key]["checks"]["replay"]["episodes"] == 3


def test_entries_that_cannot_be_re_run_are_shown_apart(tmp_path):
    root, key = _board(tmp_path)
    doc = json.loads((root / key).read_text())
    assert rerun_obstacle(doc) is None
    for name, why in [("remote", "served agent"), ("evil.mod:Agent", "outside tfp-bench"),
                      ("tfp", "records no checkpoint"), ("no-such-agent", "not installed")]:
        assert why in rerun_obstacle({**doc, "agent": {**doc["agent"], "name": name, "checkpoint_sha256": None}})
    config = {"remote": "ws://127.0.0.1:1", "served": {"agent": "random"}}
    served = {**doc, "agent": {**doc["agent"], "name": "remote", "config": config, "config_hash": config_hash(config)}}
    (root / f"state/TFP_ObjectSwap-v0/remote__adaptive__{config_hash(config)[:8]}.json").write_text(json.dumps(served))
    board = render_markdown(root)
    apart = board.index("Cannot be re-run here")
    assert board.index("| random |") < apart < board.index("| remote |")


# ------------------------------------------------------------------ seeds that replay
@pytest.mark.mujoco
def test_check_env_passes_with_a_perturbation():
    env = gym.make("TFP/ObjectSwap-v0", perturbation="light:2").unwrapped
    check_env(env, skip_render_check=True)
    a = [env.reset(seed=7)[1]["perturbation"], env.reset()[1]["perturbation"]]
    b = [env.reset(seed=7)[1]["perturbation"], env.reset()[1]["perturbation"]]
    assert a == b and a[0] != a[1]
    env.close()
