"""Evaluation runs: determinism, workers, resume after a kill, errors, oracle success."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import pytest

from tfp_bench.agents.base import AgentError
from tfp_bench.harness.evaluation import EpisodeFileWarning, EvalConfig, evaluate, load_records
from tfp_bench.harness.executor import ExecutorConfig
from tfp_bench.harness.session import Session
from tfp_bench.core.seeds import test_seeds as eval_seeds, train_seeds
from tfp_bench.board.schema import validate_results

REPO = Path(__file__).resolve().parents[1]


def _strip(doc):
    return {k: v for k, v in doc.items() if k != "created"}


def test_train_and_test_seeds_are_disjoint():
    assert not set(train_seeds(10_000)) & set(eval_seeds(10_000))


@pytest.mark.slow
def test_same_seeds_give_identical_results_and_workers_do_not_matter(tmp_path):
    cfg = EvalConfig(env_id="TFP/ObjectSwap-v0", agent="random", episodes=3)
    a = evaluate(cfg, tmp_path / "a")
    b = evaluate(cfg, tmp_path / "b")
    c = evaluate(EvalConfig(env_id="TFP/ObjectSwap-v0", agent="random", episodes=3, workers=2), tmp_path / "c")
    assert _strip(a) == _strip(b) == _strip(c)
    assert a["seeds"] == eval_seeds(3)
    assert (tmp_path / "a" / "results.json").exists()


def test_resume_after_kill_neither_loses_nor_repeats(tmp_path):
    out = tmp_path / "run"
    code = ("from tfp_bench.harness.evaluation import EvalConfig, evaluate; "
            f"evaluate(EvalConfig(env_id='TFP/ObjectSwap-v0', agent='random', episodes=4), {str(out)!r})")
    proc = subprocess.Popen([sys.executable, "-c", code], start_new_session=True)
    deadline = time.time() + 120
    while time.time() < deadline and len(list((out / "episodes").glob("*.json"))) < 1:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    before = load_records(out)
    assert 1 <= len(before) < 4, "the kill should land mid-run"
    assert not (out / "results.json").exists()
    # a half-written record (as if killed mid-write without the atomic rename) is re-run
    (out / "episodes" / "garbage.json").write_text("{not json")
    ran = []
    with pytest.warns(EpisodeFileWarning, match=r"garbage.json cannot be used \(not JSON"):
        resumed = evaluate(EvalConfig(env_id="TFP/ObjectSwap-v0", agent="random", episodes=4), out,
                           on_episode=lambda r: ran.append(r["seed"]))
    assert (out / "episodes" / "garbage.json.bad").read_text() == "{not json"  # set aside, not lost
    assert sorted(ran) == sorted(set(eval_seeds(4)) - set(before))
    fresh = evaluate(EvalConfig(env_id="TFP/ObjectSwap-v0", agent="random", episodes=4), tmp_path / "fresh")
    assert _strip(resumed) == _strip(fresh)


def test_unknown_names_list_the_valid_ones():
    with pytest.raises(ValueError, match=r"unknown env id 'TFP/Nope-v0'; valid ids"):
        Session.build("TFP/Nope-v0", "state", "random", ExecutorConfig())
    with pytest.raises(ValueError, match=r"unknown agent .nope.; valid agents: fixed-decay, gru, intercept-memoryless, "
                                         r"intercept-ref, intercept-ref-nodt, oracle, random, reactive, remote, s4d, s4d-dt, "
                                         r"tfp, tfp-no-dt"):
        Session.build("TFP/ObjectSwap-v0", "state", "nope", ExecutorConfig())
    with pytest.raises(ValueError, match=r"unknown track/obs_mode 'depth'"):
        Session.build("TFP/ObjectSwap-v0", "depth", "random", ExecutorConfig())


def test_plugin_agent_by_module_class_and_bad_chunks_name_the_agent():
    s = Session.build("TFP/ObjectSwap-v0", "state", "tests.plugin_agent:HoldHomeAgent", ExecutorConfig())
    record, td = s.run_episode(eval_seeds(1)[0])
    assert record["queries"] == td.batch_size[0] == s.agent.queries
    assert record["steps"] == 450 and not record["success"]
    assert td.get("is_init")[0].item() and not td.get("is_init")[1:].any()
    s = Session.build("TFP/ObjectSwap-v0", "state", "tests.plugin_agent:NaNAgent", ExecutorConfig())
    with pytest.raises(AgentError, match=r"the chunk returned by agent 'nan-agent' contains NaN or inf in rows \[2\]"):
        s.run_episode(0)
    with pytest.raises(ValueError, match=r"NotAnAgent, which is not a subclass of tfp_bench.agents.base.Agent"):
        Session.build("TFP/ObjectSwap-v0", "state", "tests.plugin_agent:NotAnAgent", ExecutorConfig())
    with pytest.raises(ValueError, match=r"has no attribute 'Missing'"):
        Session.build("TFP/ObjectSwap-v0", "state", "tests.plugin_agent:Missing", ExecutorConfig())


@pytest.mark.slow
@pytest.mark.parametrize("env_id", ["TFP/ObjectSwap-v0", "TFP/CountingPickPlace-v0"])
def test_oracle_through_the_executor_keeps_the_expert_success(env_id, tmp_path):
    """The committed oracle entry (100 test seeds) keeps the expert's success with irregular
    intervals, and its first episodes re-run here exactly, every field (so the entry is
    this code's: the rest of it is checked by ``tfp-bench verify``)."""
    from tfp_bench.board.replay import episode_diff

    entry = json.loads((REPO / "leaderboards/state" / env_id.replace("/", "_") / "oracle__adaptive__44136fa3.json")
                       .read_text())
    doc = evaluate(EvalConfig(env_id=env_id, agent="oracle", episodes=12, workers=2), tmp_path)
    assert doc["agent"]["privileged"] and doc["agent"]["config_hash"] == entry["agent"]["config_hash"]
    for ran, recorded in zip(doc["episodes"], entry["episodes"]):
        assert episode_diff(recorded, ran) == {}, ran["seed"]
    assert entry["summary"]["successes"] >= 98
    cvs = [e["dt_cv"] for e in entry["episodes"]]
    # the adaptive rule cuts chunks at grasps and releases, so intervals are irregular in
    # nearly every episode (a transition that falls on a chunk's last step cuts nothing)
    assert sum(cv > 0 for cv in cvs) >= 90 and sum(cvs) / len(cvs) > 0.05, cvs


def test_records_carry_the_final_stage(tmp_path):
    """Each record keeps the env's privileged progress at the end (blocks in the bin)."""
    doc = evaluate(EvalConfig(env_id="TFP/CountingPickPlace-v0", agent="oracle", episodes=2, workers=1), tmp_path)
    env = gym.make("TFP/CountingPickPlace-v0")
    for rec in doc["episodes"]:
        _, info = env.reset(seed=rec["seed"])
        assert rec["success"] and rec["stage"] == info["n_target"]
    env.close()
    assert validate_results(doc, min_episodes=2) == []


def test_resuming_a_folder_of_another_run_is_refused(tmp_path):
    out = tmp_path / "run"
    evaluate(EvalConfig(env_id="TFP/ObjectSwap-v0", agent="random", episodes=1), out)
    identity = json.loads((out / "run.json").read_text())
    assert identity["agent"] == "random" and identity["checkpoint_sha256"] is None
    # more episodes of the same run resume it
    assert evaluate(EvalConfig(env_id="TFP/ObjectSwap-v0", agent="random", episodes=2), out)["summary"]["episodes"] == 2
    with pytest.raises(ValueError, match=r"holds 2 episode\(s\) of a different run \(agent: folder has 'random', "
                                         r"this run has 'oracle'.*another --out"):
        evaluate(EvalConfig(env_id="TFP/ObjectSwap-v0", agent="oracle", episodes=2), out)
    with pytest.raises(ValueError, match=r"different run \(executor settings differ\)"):
        evaluate(EvalConfig(env_id="TFP/ObjectSwap-v0", agent="random", episodes=2,
                            executor=ExecutorConfig(schedule="full")), out)
    assert len(load_records(out)) == 2  # nothing was mixed in or lost
    (out / "run.json").write_text("{broken")
    with pytest.raises(ValueError, match=r"cannot read run.json"):
        evaluate(EvalConfig(env_id="TFP/ObjectSwap-v0", agent="random", episodes=2), out)
    (out / "run.json").unlink()
    with pytest.raises(ValueError, match=r"holds 2 episode\(s\) but no run.json"):
        evaluate(EvalConfig(env_id="TFP/ObjectSwap-v0", agent="random", episodes=2), out)
