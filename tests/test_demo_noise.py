"""DART's noise injection: the expert's executed arm actions are perturbed, seeded by the
episode, while the recorded labels stay the expert's clean chunks at the states reached."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest
from typer.testing import CliRunner

import tfp_bench  # noqa: F401
from tfp_bench.cli import app
from tfp_bench.core.budgets import get_budget
from tfp_bench.envs import task_spec
from tfp_bench.harness.demo_noise import QUIET_LAST, DemoNoise, check_demo_noise
from tfp_bench.harness.executor import ExecutorConfig
from tfp_bench.harness.session import Session
from tfp_bench.pipeline.outputs import Outputs
from tfp_bench.pipeline.spec import AgentSpec, RunSpec
from tfp_bench.training.dataset import collect, load_dataset

pytestmark = pytest.mark.mujoco

ENV_ID = "TFP/OccludedIntercept-v0"
runner = CliRunner()


def _noises(sigma: float, seed: int) -> np.ndarray:
    """(120, 5) the noise of every step of one episode (its step limit is 120)."""
    env = DemoNoise(gym.make(ENV_ID), sigma)
    env.reset(seed=seed)
    out = []
    for _ in range(120):
        env.step(np.zeros(5, dtype=np.float32))
        out.append(env.last_noise.copy())
    env.close()
    return np.array(out)


def test_the_noise_is_on_the_arm_only_at_its_scale_and_seeded_by_the_episode():
    a, b, c = _noises(0.1, 3), _noises(0.1, 3), _noises(0.1, 4)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert not a[:, 4].any()                                   # the gripper command as planned
    noisy = a[: 120 - QUIET_LAST, :4]
    np.testing.assert_allclose(noisy.std(axis=0), 0.1, rtol=0.25)   # ee_delta in [-1, 1]: sigma itself
    assert noisy.all() and not a[120 - QUIET_LAST:].any()   # the last steps run as planned, to end at rest
    assert not _noises(0.0, 3).any()


@pytest.mark.parametrize("bad", [-0.1, 1.5, float("nan"), True, "0.1"])
def test_bad_noise_levels_are_refused(bad):
    with pytest.raises(ValueError, match=r"demonstration noise must be a number in \[0, 1\]"):
        check_demo_noise(bad)


def test_the_recorded_chunks_are_the_experts_not_the_noisy_actions_run():
    session = Session.build(ENV_ID, "state", "oracle", ExecutorConfig(), demo_noise=0.05)
    noisy = session.chunked.env
    assert isinstance(noisy, DemoNoise)
    applied, plain = [], noisy.action
    noisy.action = lambda a: applied.append(out := plain(a)) or out
    record, roll = session.run_episode(7)
    chunks, executed = roll.get("action").numpy(), roll.get(("next", "executed")).numpy()
    labels = np.concatenate([c[:e] for c, e in zip(chunks, executed)])
    applied = np.array(applied)
    assert len(applied) == len(labels) == record["steps"]
    np.testing.assert_array_equal(applied[:, 4], labels[:, 4])
    assert np.abs(applied[:, :4] - labels[:, :4]).mean() > 0.02   # run with noise, labelled without
    session.close()


def test_collect_records_the_noise_and_replays(tmp_path):
    sigma = task_spec(ENV_ID).demo_noise
    a = collect(ENV_ID, 4, tmp_path / "a", inject_noise=sigma)
    b = collect(ENV_ID, 4, tmp_path / "b", inject_noise=sigma)
    clean = collect(ENV_ID, 4, tmp_path / "c")
    assert a["inject_noise"] == sigma and "inject_noise" not in clean
    assert a["sha256"] == b["sha256"] != clean["sha256"]
    assert a["expert_success"] >= 3                     # the registered level keeps the expert succeeding
    assert load_dataset(tmp_path / "a")[1]["inject_noise"] == sigma


def test_the_cli_and_the_dart_budget(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    r = runner.invoke(app, ["collect", "--env", ENV_ID, "--episodes", "2", "--inject-noise", "0.05"])
    assert r.exit_code == 0, r.output
    meta = json.loads((tmp_path / "data" / "TFP_OccludedIntercept-v0__state__adaptive__2__noise0.05" / "meta.json")
                      .read_text())
    assert meta["inject_noise"] == 0.05
    r = runner.invoke(app, ["collect", "--env", ENV_ID, "--episodes", "2", "--inject-noise", "2"])
    assert r.exit_code == 2 and "--inject-noise" in r.output
    assert get_budget("dart").inject_noise and not get_budget("standard").inject_noise
    spec = RunSpec.resolve(AgentSpec.resolve("tfp", budget="dart"), ENV_ID, outputs=Outputs(tmp_path))
    assert spec.demo_noise() == task_spec(ENV_ID).demo_noise
    assert spec.dataset_dir().name.endswith(f"__noise{task_spec(ENV_ID).demo_noise:g}")


def test_the_a1_expert_takes_its_deltas_from_the_target_the_env_holds():
    """A disturbed TCP target (what noise or a learner leaves) is corrected by the next
    chunk's first delta, not carried through the rest of the episode."""
    from tfp_bench.envs import expert_rng, make_expert

    env = gym.make("TFP/ObjectSwap-v2")
    env.reset(seed=3)
    expert = make_expert("TFP/ObjectSwap-v2", expert_rng(3))
    expert.reset(env)
    planned = expert.predict_chunk(env, 10)
    ee = env.unwrapped.ee_controller
    ee.pos = ee.pos + np.array([0.005, 0.0, 0.0])      # 5 mm off along x
    corrected = expert.predict_chunk(env, 10)
    step = ee.config.pos_step
    assert corrected[0, 0] == pytest.approx(planned[0, 0] - 0.005 / step, abs=1e-6)
    np.testing.assert_allclose(corrected[1:], planned[1:], atol=1e-6)   # back on the path after one step
    env.close()


@pytest.mark.slow
def test_the_object_swap_expert_still_succeeds_under_its_registered_noise():
    env_id = "TFP/ObjectSwap-v2"
    session = Session.build(env_id, "state", "oracle", ExecutorConfig(), demo_noise=task_spec(env_id).demo_noise)
    wins = sum(session.run_episode(seed)[0]["success"] for seed in range(5))
    session.close()
    assert wins >= 4
