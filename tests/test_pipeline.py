"""The typed run spec: resolved once, it owns the checkpoint path, the run folder and the
defaults every command uses; wrong combinations fail before any work; the renamed
spellings still work with a warning."""

from __future__ import annotations

import importlib
import sys
import warnings
from pathlib import Path

import pytest

from tfp_bench.agents.checkpoint import default_path
from tfp_bench.core.budgets import DEFAULT_BUDGET, get_budget
from tfp_bench.pipeline.outputs import Outputs
from tfp_bench.pipeline.spec import AgentSpec, RunSpec, agent_or_memory, perturbation_conditions

ENV = "TFP/ObjectSwap-v1"


def test_a_learned_run_owns_its_checkpoint_run_folder_and_data(tmp_path):
    spec = RunSpec.resolve("gru", ENV, "state", "jitter", outputs=tmp_path, train_seed=3, noise_scale=0.0)
    assert spec.agent == AgentSpec("gru", True, "", DEFAULT_BUDGET, 3, 0.0)
    assert spec.checkpoint_path() == default_path("gru", ENV, "state", DEFAULT_BUDGET, 3, tmp_path / "checkpoints")
    assert spec.run_dir() == tmp_path / "runs" / f"gru__TFP_ObjectSwap-v1__state__jitter__{DEFAULT_BUDGET}__seed3__noise0"
    assert spec.dataset_dir() == Outputs(tmp_path).dataset_dir(ENV, "state", "adaptive", get_budget(DEFAULT_BUDGET).demos)
    # the agent is handed its weights, not a rule to find them by
    assert spec.agent_options() == {"checkpoint": str(spec.checkpoint_path()), "noise_scale": 0.0}
    cfg = spec.under("noise:2").eval_config(episodes=7)
    assert (cfg.agent, cfg.executor.schedule, cfg.perturbation, cfg.episodes) == ("gru", "jitter", "noise:2", 7)
    assert spec.under("noise:2").run_dir().name.endswith("__noise0__noise-2")
    assert spec.argv() == ("--agent", "gru", "--env", ENV, "--track", "state", "--schedule", "jitter", "--budget",
                           DEFAULT_BUDGET, "--train-seed", "3", "--noise-scale", "0")


def test_a_scripted_run_has_no_training(tmp_path):
    spec = RunSpec.resolve("oracle", ENV, outputs=tmp_path)
    assert not spec.agent.learned and spec.agent.budget is None and spec.checkpoint_path() is None
    assert spec.run_dir() == tmp_path / "runs" / "oracle__TFP_ObjectSwap-v1__state__adaptive"
    assert spec.agent_options() == {}
    with pytest.raises(ValueError, match="not trained here"):
        spec.dataset_dir()


@pytest.mark.parametrize(("args", "kwargs", "message"), [
    (("oracle", ENV), {"budget": "large"}, r"--budget/--train-seed given, but agent 'oracle'"),
    (("oracle", ENV), {"noise_scale": 0.5}, r"--noise-scale given, but agent 'oracle'"),
    (("oracle", ENV), {"checkpoint": "w.pt"}, r"loads no checkpoint"),
    (("tfp", ENV), {"remote": "ws://x:1"}, r"--remote and --remote-timeout are for --agent remote"),
    (("remote", ENV), {}, r"--agent remote needs --remote"),
    (("tfp", ENV), {"budget": "huge"}, r"unknown budget 'huge'; valid: quick, standard, long, large"),
    (("nope", ENV), {}, r"unknown agent 'nope'"),
    (("tfp", "TFP/Nope-v0"), {}, r"unknown env id"),
    (("tfp", ENV, "depth"), {}, r"unknown track/obs_mode 'depth'"),
    (("tfp", ENV, "state", "sometimes"), {}, r"unknown schedule 'sometimes'"),
    (("tfp", ENV), {"perturbation": "wind:2"}, r"wind"),
])
def test_wrong_runs_fail_before_any_work(args, kwargs, message):
    with pytest.raises(ValueError, match=message):
        RunSpec.resolve(*args, **kwargs)


def test_agent_or_memory_and_perturbation_conditions():
    assert agent_or_memory("tfp", "") == "tfp"
    with pytest.raises(ValueError, match="not both"):
        agent_or_memory("tfp", "tests.plugin_memory:Leaky")
    with pytest.raises(ValueError, match="give --agent NAME"):
        agent_or_memory("", "")
    assert perturbation_conditions([]) == [None]
    assert perturbation_conditions(["noise:2,robot:1", "noise:2"]) == ["noise:2", "robot:1"]
    with pytest.raises(ValueError, match="--perturb"):
        perturbation_conditions(["noise:9"])


def test_the_full_budget_is_now_long_with_a_warning(tmp_path):
    with pytest.warns(FutureWarning, match="budget 'full' is now called 'long'"):
        spec = RunSpec.resolve("tfp", ENV, outputs=tmp_path, budget="full")
    assert spec.agent.budget == "long" and "__long__seed0" in spec.checkpoint_path().name


def test_the_old_agent_module_still_imports_with_a_warning():
    from tfp_bench.agents import base, registry

    sys.modules.pop("tfp_bench.agent", None)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        old = importlib.import_module("tfp_bench.agent")
    assert any(issubclass(w.category, DeprecationWarning) and "tfp_bench.agents.base" in str(w.message)
               for w in caught)
    assert old.Agent is base.Agent and old.make_agent is registry.make_agent


def test_the_library_never_imports_the_command_line():
    root = Path(__file__).resolve().parents[1]
    offenders = [p for folder in ("tfp_bench", "envs", "agents") for p in (root / folder).rglob("*.py")
                 if "cli" not in p.relative_to(root).parts and "tfp_bench.cli" in p.read_text(encoding="utf-8")]
    assert not offenders
