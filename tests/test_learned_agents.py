"""Training and running the learned agents end to end (tiny budgets), and checkpoint errors."""

from __future__ import annotations

import json

import pytest
import torch

from tfp_bench.agents.configs import AGENT_NAMES, PolicyConfig, config_for
from tfp_bench.agents.memory import memory_spec
from tfp_bench.checkpoint import load_checkpoint
from tfp_bench.dataset import collect
from tfp_bench.executor import ExecutorConfig
from tfp_bench.harness import Session
from tfp_bench.results import file_sha256
from tfp_bench.training import TrainConfig, train

TINY = {"d_h": 32, "d_x": 32, "enc_hidden": 32, "dec_width": 32, "dec_blocks": 1}


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    out = tmp_path_factory.mktemp("demos") / "swap"
    collect("TFP/ObjectSwap-v0", 2, out)
    return out


def _tiny(agent):
    return {k: (0 if (k == "d_h" and not memory_spec(agent).stateful) else v) for k, v in TINY.items()}


@pytest.mark.parametrize("agent", AGENT_NAMES)
def test_train_then_evaluate_through_the_executor(agent, demos, tmp_path):
    ck = train(demos, agent, tmp_path / f"{agent}.pt", TrainConfig(steps=6, batch_episodes=2, unroll=4, log_every=3),
               policy_overrides=_tiny(agent))
    loaded = load_checkpoint(ck, agent=agent, env_id="TFP/ObjectSwap-v0", track="state")
    assert [e["step"] for e in loaded["log"]] == [3, 6]
    s = Session.build("TFP/ObjectSwap-v0", "state", agent, ExecutorConfig(), {"checkpoint": str(ck)})
    rec_a, td = s.run_episode(5)
    rec_b, td_b = s.run_episode(5)
    assert rec_a == rec_b and torch.equal(td.get("action"), td_b.get("action"))  # seeded sampling
    assert rec_a["steps"] == 450
    if agent == "reactive":
        assert "memory" not in td.keys()
    else:
        assert td.get("memory").shape[-1] == 32
        assert not torch.equal(td.get("memory")[1], td.get("memory")[-1])  # the belief moves


@pytest.mark.parametrize("mode", ["eatb", "shuffled", "full-episode"])
def test_training_is_deterministic(mode, demos, tmp_path):
    cfg = TrainConfig(steps=4, batch_episodes=2, unroll=3, mode=mode, seed=3)
    a = load_checkpoint(train(demos, "tfp", tmp_path / "a.pt", cfg, policy_overrides=TINY))
    b = load_checkpoint(train(demos, "tfp", tmp_path / "b.pt", cfg, policy_overrides=TINY))
    for k in a["state_dict"]:
        assert torch.equal(a["state_dict"][k], b["state_dict"][k]), k
    assert a["dataset_sha256"] and a["train_config"]["mode"] == mode


def test_checkpoint_errors(demos, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # default checkpoint paths are relative: keep the user's out of it
    ck = train(demos, "gru", tmp_path / "gru.pt", TrainConfig(steps=1, batch_episodes=1, unroll=2),
               policy_overrides=TINY)
    with pytest.raises(ValueError, match=r"was trained on TFP/ObjectSwap-v0, cannot run on TFP/CountingPickPlace-v0"):
        Session.build("TFP/CountingPickPlace-v0", "state", "gru", ExecutorConfig(), {"checkpoint": str(ck)})
    with pytest.raises(ValueError, match=r"trained on the 'state' track, cannot run on 'rgb'"):
        load_checkpoint(ck, track="rgb")
    with pytest.raises(ValueError, match=r"holds agent 'gru', not 'tfp'"):
        Session.build("TFP/ObjectSwap-v0", "state", "tfp", ExecutorConfig(), {"checkpoint": str(ck)})
    bad = tmp_path / "broken.pt"
    bad.write_bytes(ck.read_bytes()[:200])
    with pytest.raises(ValueError, match=rf"corrupt checkpoint {bad}"):
        load_checkpoint(bad)
    with pytest.raises(ValueError, match=r"no checkpoint for agent 's4d' on TFP/ObjectSwap-v0"):
        Session.build("TFP/ObjectSwap-v0", "state", "s4d", ExecutorConfig(),
                      {})


def test_config_validation():
    with pytest.raises(ValueError, match=r"unknown agent 'lstm'; valid memory agents: tfp, tfp-no-dt"):
        config_for("lstm")
    with pytest.raises(ValueError, match=r"PolicyConfig.d_h must be 0 for the memoryless 'reactive' agent"):
        PolicyConfig(memory="reactive", d_h=256)
    with pytest.raises(ValueError, match=r"TrainConfig.mode: unknown 'tbptt'"):
        TrainConfig(mode="tbptt")


def test_checkpoints_are_found_by_budget_and_seed(demos, tmp_path, monkeypatch):
    """``train`` writes to the path of its budget and seed; ``eval`` and ``run`` look there,
    so a checkpoint of one budget is never evaluated as another's."""
    from typer.testing import CliRunner

    from tfp_bench.checkpoint import default_path
    from tfp_bench.cli import app

    monkeypatch.chdir(tmp_path)
    quick = default_path("tfp", "TFP/ObjectSwap-v0", "state", "quick", 0)
    train(demos, "tfp", quick, TrainConfig(steps=2, batch_episodes=1, unroll=2), policy_overrides=TINY)
    r = CliRunner().invoke(app, ["eval", "--agent", "tfp", "--budget", "large", "--episodes", "1"])
    assert r.exit_code == 2, r.output
    flat = " ".join(r.output.split())
    assert "no checkpoint for agent 'tfp' on TFP/ObjectSwap-v0 (state track, budget 'large')" in flat
    assert "TFP_ObjectSwap-v0__state__tfp__large__seed0.pt" in flat and not (tmp_path / "runs").exists()
    r = CliRunner().invoke(app, ["eval", "--agent", "tfp", "--train-seed", "3", "--episodes", "1"])
    assert r.exit_code == 2 and "__seed3.pt" in " ".join(r.output.split())
    r = CliRunner().invoke(app, ["eval", "--agent", "tfp", "--episodes", "1"])  # quick, seed 0: found
    assert r.exit_code == 0, r.output
    doc = json.loads((tmp_path / "runs" / "tfp__TFP_ObjectSwap-v0__state__adaptive__quick__seed0" / "results.json")
                     .read_text())
    assert doc["agent"]["checkpoint_sha256"] == file_sha256(quick)


def test_training_device_is_checked_and_recorded(demos, tmp_path):
    from typer.testing import CliRunner

    from tfp_bench.cli import app
    from tfp_bench.training import resolve_device

    with pytest.raises(ValueError, match=r"unknown device 'tpu'; expected auto, cpu, cuda or cuda:N"):
        resolve_device("tpu")
    r = CliRunner().invoke(app, ["train", "--agent", "tfp", "--device", "tpu", "--out", str(tmp_path / "x.pt")])
    assert r.exit_code == 2 and "unknown device 'tpu'" in r.output and not (tmp_path / "x.pt").exists()
    cfg = TrainConfig(steps=3, batch_episodes=2, unroll=2, seed=1)
    cpu = load_checkpoint(train(demos, "tfp", tmp_path / "cpu.pt", cfg, policy_overrides=TINY, device="cpu"))
    assert cpu["device"] == "cpu"
    if not torch.cuda.is_available():
        with pytest.raises(ValueError, match=r"requested, but this torch .* sees no CUDA device"):
            resolve_device("cuda")
        assert resolve_device("auto").type == "cpu"
        return
    gpu = load_checkpoint(train(demos, "tfp", tmp_path / "gpu.pt", cfg, policy_overrides=TINY, device="cuda"))
    assert gpu["device"].startswith("cuda") and all(v.device.type == "cpu" for v in gpu["state_dict"].values())
    for k, v in cpu["state_dict"].items():  # same random streams: only float rounding differs
        assert torch.allclose(v, gpu["state_dict"][k], atol=1e-4), k
