"""Training and running the learned agents end to end (tiny budgets), and checkpoint errors."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from tfp_bench.agents.configs import AGENT_NAMES, PolicyConfig, config_for
from tfp_bench.agents.memory import memory_spec
from tfp_bench.agents.model import MemoryPolicy
from tfp_bench.agents.checkpoint import load_checkpoint
from tfp_bench.training.dataset import collect
from tfp_bench.harness.executor import ExecutorConfig
from tfp_bench.harness.session import Session
from tfp_bench.harness.results import file_sha256
from tfp_bench.training.train import TrainConfig, train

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
    # the camera-only fields stay out of a state checkpoint, so state hashes keep their values
    assert set(a["train_config"]) == {"steps", "batch_episodes", "unroll", "lr", "weight_decay", "grad_clip", "mode",
                                      "seed", "log_every"}
    assert "image_encoder" not in a["policy_config"]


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

    from tfp_bench.agents.checkpoint import default_path
    from tfp_bench.cli import app

    monkeypatch.chdir(tmp_path)
    quick = default_path("tfp", "TFP/ObjectSwap-v0", "state", "quick", 0)
    train(demos, "tfp", quick, TrainConfig(steps=2, batch_episodes=1, unroll=2), policy_overrides=TINY)
    r = CliRunner().invoke(app, ["eval", "--agent", "tfp", "--env", "TFP/ObjectSwap-v0", "--budget", "large", "--episodes", "1"])
    assert r.exit_code == 2, r.output
    flat = " ".join(r.output.split())
    assert "no checkpoint for agent 'tfp' on TFP/ObjectSwap-v0 (state track, budget 'large')" in flat
    assert "TFP_ObjectSwap-v0__state__tfp__large__seed0.pt" in flat and not (tmp_path / "runs").exists()
    r = CliRunner().invoke(app, ["eval", "--agent", "tfp", "--env", "TFP/ObjectSwap-v0", "--budget", "quick", "--train-seed", "3", "--episodes", "1"])
    assert r.exit_code == 2 and "__seed3.pt" in " ".join(r.output.split())
    r = CliRunner().invoke(app, ["eval", "--agent", "tfp", "--env", "TFP/ObjectSwap-v0", "--budget", "quick", "--episodes", "1"])  # seed 0: found
    assert r.exit_code == 0, r.output
    doc = json.loads((tmp_path / "runs" / "tfp__TFP_ObjectSwap-v0__state__adaptive__quick__seed0" / "results.json")
                     .read_text())
    assert doc["agent"]["checkpoint_sha256"] == file_sha256(quick)


def test_training_device_is_checked_and_recorded(demos, tmp_path):
    from typer.testing import CliRunner

    from tfp_bench.cli import app
    from tfp_bench.training.train import resolve_device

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


def test_a_checkpoint_at_its_old_name_is_converted_when_its_budget_matches(demos, tmp_path, monkeypatch):
    from tfp_bench.agents.checkpoint import default_path, find_checkpoint, legacy_path, save_checkpoint

    monkeypatch.chdir(tmp_path)
    ck = load_checkpoint(train(demos, "gru", tmp_path / "g.pt", TrainConfig(steps=2, batch_episodes=1, unroll=2),
                               policy_overrides=TINY))
    old = legacy_path("gru", "TFP/ObjectSwap-v0", "state")
    assert old.name == "TFP_ObjectSwap-v0__state__gru.pt"  # the name tfp-bench 0.1 wrote
    save_checkpoint(old, {k: v for k, v in ck.items() if k not in ("format", "version")})
    # trained for 2 steps: not the quick budget's 6000, so it is neither moved nor used
    assert not find_checkpoint("gru", "TFP/ObjectSwap-v0", "state", "quick", 0).exists() and old.exists()
    payload = {k: v for k, v in ck.items() if k not in ("format", "version")}
    save_checkpoint(old, {**payload, "train_config": {**payload["train_config"], "steps": 6000}})
    assert not find_checkpoint("gru", "TFP/ObjectSwap-v0", "state", "quick", 1).exists()  # another seed
    new = find_checkpoint("gru", "TFP/ObjectSwap-v0", "state", "quick", 0)
    assert new == default_path("gru", "TFP/ObjectSwap-v0", "state", "quick", 0) and new.exists() and not old.exists()
    # found by name (the agent's own look-up, as a policy server makes it), and loads
    s = Session.build("TFP/ObjectSwap-v0", "state", "gru", ExecutorConfig(), {"budget": "quick"})
    for k, v in ck["state_dict"].items():
        assert torch.equal(s.agent.policy.state_dict()[k], v)
    s.close()


def test_evaluation_workers_do_not_import_training(demos, tmp_path):
    """An evaluation worker builds the agent from the model alone (``MemoryPolicy.from_checkpoint``)."""
    import subprocess
    import sys

    ck = train(demos, "tfp", tmp_path / "t.pt", TrainConfig(steps=1, batch_episodes=1, unroll=2), policy_overrides=TINY)
    code = ("import sys; from tfp_bench.harness.evaluation import _init_worker, EvalConfig; "
            f"_init_worker(EvalConfig(env_id='TFP/ObjectSwap-v0', agent='tfp', agent_options={{'checkpoint': {str(ck)!r}}}), {str(tmp_path / 'run')!r}); "
            "print(sorted(m for m in ('tfp_bench.training.train', 'tfp_bench.training.dataset') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().splitlines()[-1] == "[]"


class LeakyMemory(torch.nn.Module):
    """A memory written for the test below: h <- 0.5 h + tanh(W x)."""

    def __init__(self, d_x: int, d_h: int) -> None:
        super().__init__()
        self.inp = torch.nn.Linear(d_x, d_h)

    def step(self, x, h, dt):
        return 0.5 * h + torch.tanh(self.inp(x))


def test_a_new_memory_is_one_class_and_one_row(demos, tmp_path, monkeypatch):
    """The claim CONTRIBUTING makes: with a class and a row, the memory is an agent that
    trains, is listed and evaluates by name, with no other edit."""
    from tfp_bench.agents.registry import available_agents
    from tfp_bench.agents.memory import MEMORIES, MemorySpec

    monkeypatch.setitem(MEMORIES, "leaky", MemorySpec(lambda d_x, d_h, dt0: LeakyMemory(d_x, d_h), False, "leaky"))
    assert "leaky" in available_agents()
    ck = train(demos, "leaky", tmp_path / "leaky.pt", TrainConfig(steps=2, batch_episodes=1, unroll=2),
               policy_overrides=TINY)
    s = Session.build("TFP/ObjectSwap-v0", "state", "leaky", ExecutorConfig(), {"checkpoint": str(ck)})
    record, td = s.run_episode(1_000_000)
    s.close()
    assert record["queries"] == td.batch_size[0] and td.get("memory").shape[-1] == TINY["d_h"]


def test_the_sampling_noise_scale_is_recorded_checked_and_verified(demos, tmp_path):
    from tfp_bench.harness.evaluation import EvalConfig, evaluate
    from tfp_bench.board.replay import verify
    from tfp_bench.core.seeds import EpisodeRng

    ck = train(demos, "tfp", tmp_path / "t.pt", TrainConfig(steps=2, batch_episodes=1, unroll=2), policy_overrides=TINY)
    base = Session.build("TFP/ObjectSwap-v0", "state", "tfp", ExecutorConfig(), {"checkpoint": str(ck)})
    central = Session.build("TFP/ObjectSwap-v0", "state", "tfp", ExecutorConfig(),
                            {"checkpoint": str(ck), "noise_scale": 0.0})
    assert "noise_scale" not in base.agent.config()  # the default keeps earlier results' hashes
    assert central.agent.config()["noise_scale"] == 0.0
    a, b = central.agent, base.agent
    for agent in (a, b):
        agent.reset(EpisodeRng.of_episode(3))
    obs, _ = central.chunked.unwrapped.reset(seed=3)
    assert not np.allclose(a.act(obs, 0.5, "swap"), b.act(obs, 0.5, "swap"))
    with pytest.raises(ValueError, match="option noise_scale must be a finite number >= 0, got -1"):
        Session.build("TFP/ObjectSwap-v0", "state", "tfp", ExecutorConfig(), {"checkpoint": str(ck), "noise_scale": -1})
    cfg = EvalConfig(env_id="TFP/ObjectSwap-v0", agent="tfp", track="state", episodes=1, executor=ExecutorConfig(),
                     agent_options={"checkpoint": str(ck), "noise_scale": 0.0})
    doc = evaluate(cfg, tmp_path / "run")
    assert doc["agent"]["config"]["noise_scale"] == 0.0
    assert verify(doc, [doc["episodes"][0]["seed"]], [ck]).ok


@pytest.mark.slow
def test_the_rgb_track_runs_end_to_end_at_the_track_image_size(tmp_path):
    """Demonstrations, training and evaluation on the rgb track all see the track's 64 px
    cameras (not the env's 128 px default), and the policy reads both cameras."""
    out = collect("TFP/ObjectSwap-v1", 1, tmp_path / "demos", track="rgb")
    assert {"front_rgb", "wrist_rgb"} <= set(out["obs_keys"]) and "objects" not in out["obs_keys"]
    ck = train(tmp_path / "demos", "tfp", tmp_path / "tfp.pt", TrainConfig(steps=2, batch_episodes=1, unroll=2,
                                                                          log_every=1), policy_overrides=TINY)
    loaded = load_checkpoint(ck, agent="tfp", env_id="TFP/ObjectSwap-v1", track="rgb")
    assert loaded["camera_keys"] == ["front_rgb", "wrist_rgb"]
    with pytest.raises(ValueError, match="trained on the 'rgb' track, cannot run on 'state'"):
        load_checkpoint(ck, track="state")
    s = Session.build("TFP/ObjectSwap-v1", "rgb", "tfp", ExecutorConfig(), {"checkpoint": str(ck)})
    rec, td = s.run_episode(3)
    assert td.get("front_rgb").shape[1:] == (64, 64, 3) and td.get("wrist_rgb").dtype == torch.uint8
    assert rec["steps"] == 450 and td.get("memory").shape[-1] == 32
    s.close()
    assert loaded["policy_config"]["image_encoder"] == "keypoints" and loaded["train_config"]["image_shift"] == 4
    again = load_checkpoint(train(tmp_path / "demos", "tfp", tmp_path / "again.pt",
                                  TrainConfig(steps=2, batch_episodes=1, unroll=2, log_every=1), policy_overrides=TINY))
    assert all(torch.equal(v, again["state_dict"][k]) for k, v in loaded["state_dict"].items())  # shifts are seeded
    # a checkpoint from before the field existed (no image_encoder) is the average-pooled CNN
    old = train(tmp_path / "demos", "tfp", tmp_path / "old.pt", TrainConfig(steps=1, batch_episodes=1, unroll=2,
                                                                             log_every=1, image_shift=0),
                policy_overrides={**TINY, "image_encoder": "pool"})
    ck = torch.load(old, weights_only=False)
    del ck["policy_config"]["image_encoder"]
    policy = MemoryPolicy.from_checkpoint(ck)
    assert isinstance(policy.encoder.cnns[0][-1], torch.nn.Linear) and policy.encoder.cnns[0][-1].in_features == 512


def test_an_entry_verifies_from_a_retrained_checkpoint(demos, tmp_path):
    """Retraining gives the same weights in another file (its log differs: timings, or
    here a different ``log_every``, which changes no weight): verify finds it by the
    weights hash the entry records, or, for an entry without one, by its recipe; a
    checkpoint of the recipe whose weights differ is named and refused."""
    import copy
    from dataclasses import replace

    from tfp_bench.agents.checkpoint import save_checkpoint
    from tfp_bench.harness.evaluation import EvalConfig, evaluate
    from tfp_bench.board.schema import validate_results
    from tfp_bench.board.replay import VerificationError, verify

    cfg = TrainConfig(steps=2, batch_episodes=1, unroll=2)
    a = train(demos, "tfp", tmp_path / "a.pt", cfg, policy_overrides=TINY)
    doc = evaluate(EvalConfig(env_id="TFP/ObjectSwap-v0", agent="tfp", track="state", episodes=1,
                              executor=ExecutorConfig(), agent_options={"checkpoint": str(a)}), tmp_path / "run")
    assert doc["agent"]["weights_sha256"] == load_checkpoint(a)["weights_sha256"]
    assert validate_results(doc, min_episodes=1) == []
    bad = copy.deepcopy(doc)
    bad["agent"]["weights_sha256"] = "a1b2"
    assert validate_results(bad, min_episodes=1) == ["agent.weights_sha256: expected 64 hex digits, got 'a1b2'"]
    re = train(demos, "tfp", tmp_path / "re" / "b.pt", replace(cfg, log_every=1), policy_overrides=TINY)
    assert file_sha256(re) != doc["agent"]["checkpoint_sha256"]
    assert load_checkpoint(re)["train_config"]["log_every"] != doc["agent"]["config"]["train"]["log_every"]
    seeds = [doc["episodes"][0]["seed"]]

    r = verify(doc, seeds, [tmp_path / "re"])
    assert r.ok and r.found_by == "weights" and r.checkpoint == str(re)
    assert verify(doc, seeds, [tmp_path / "re", a]).found_by == "file"  # the recorded file comes first
    older = copy.deepcopy(doc)
    del older["agent"]["weights_sha256"]  # an entry written before the field
    r = verify(older, seeds, [tmp_path / "re"])
    assert r.ok and r.found_by == "recipe"

    other = train(demos, "tfp", tmp_path / "other" / "c.pt", TrainConfig(steps=2, batch_episodes=1, unroll=2, seed=1),
                  policy_overrides=TINY)
    with pytest.raises(VerificationError, match="is not among .*by file, weights or recipe"):
        verify(older, seeds, [other])
    ck = torch.load(re, weights_only=True)
    ck["state_dict"] = {k: v + 1e-3 if v.is_floating_point() else v for k, v in ck["state_dict"].items()}
    moved = save_checkpoint(tmp_path / "moved" / "b.pt", ck)
    with pytest.raises(VerificationError, match=r"moved/b.pt \(weights sha256 .*\) was trained from the same recipe "
                                                r"but its weights differ"):
        verify(doc, seeds, [moved])
