"""A memory from another package: pip installs a small package the test writes, whose
entry point (group ``tfp_bench.memories``) names an ``nn.Module`` with ``step(x, h, dt)``;
it then trains, evaluates and reaches a leaderboard with the shared policy and executor,
by its entry-point name and by its ``package.module:Class`` target (``--memory``), in
fresh processes that know nothing but the installed package."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import pytest

from tfp_bench.agents.memory import memory_spec, spec_from_target

PACKAGE = '''
"""A leaky-integrator memory, packaged outside tfp-bench."""
import torch
from torch import nn


class LeakyMemory(nn.Module):
    """h <- a h + (1 - a) tanh(W x), a = exp(-dt / tau) with a learned tau."""

    uses_dt = True

    def __init__(self, d_x, d_h):
        super().__init__()
        self.inp = nn.Linear(d_x, d_h)
        self.log_tau = nn.Parameter(torch.zeros(d_h))

    def gates(self, x, h, dt):
        k = torch.exp(-dt / self.log_tau.exp())
        return {"tau": self.log_tau.exp().expand_as(h), "k": k, "g": 1 - k}

    def step(self, x, h, dt):
        k = self.gates(x, h, dt)["k"]
        return k * h + (1 - k) * torch.tanh(self.inp(x))


class NotAMemory:
    pass
'''

PYPROJECT = '''
[build-system]
requires = ["setuptools"]
build-backend = "setuptools.build_meta"

[project]
name = "leaky-memory"
version = "0.1.0"

[project.entry-points."tfp_bench.memories"]
leaky = "leaky_memory:LeakyMemory"
'''

SCRIPT = '''
import json, sys
from pathlib import Path
from tfp_bench.training.dataset import collect
from tfp_bench.harness.evaluation import EvalConfig, evaluate
from tfp_bench.board.leaderboard import submit
from tfp_bench.training.train import TrainConfig, train
from tfp_bench.agents.registry import learned_agent_names

root = Path(sys.argv[1])
name = sys.argv[2]
tiny = {"d_h": 16, "d_x": 16, "enc_hidden": 16, "dec_width": 16, "dec_blocks": 1}
if not (root / "demos").exists():
    collect("TFP/ObjectSwap-v1", 2, root / "demos")
ck = train(root / "demos", name, root / (name.replace(":", "_") + ".pt"), TrainConfig(steps=2, batch_episodes=2, unroll=2),
           policy_overrides=tiny)
doc = evaluate(EvalConfig(env_id="TFP/ObjectSwap-v1", agent=name, episodes=1, record_memory=True,
                          agent_options={"checkpoint": str(ck)}), root / ("run-" + name.replace(":", "_")))
entry = submit(root / ("run-" + name.replace(":", "_")) / "results.json", root / "lb", min_episodes=1,
               allow_dirty=True)
print(json.dumps({"agent": doc["agent"]["name"], "episodes": len(doc["episodes"]), "entry": str(entry),
                  "ck": str(ck), "listed": name in learned_agent_names()}))
'''


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """The package installed (pip, --target) into a folder; its PYTHONPATH."""
    tmp = tmp_path_factory.mktemp("plugin")
    src = tmp / "src"
    (src / "leaky_memory").mkdir(parents=True)
    (src / "leaky_memory" / "__init__.py").write_text(textwrap.dedent(PACKAGE))
    (src / "pyproject.toml").write_text(textwrap.dedent(PYPROJECT))
    site = tmp / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation",
                    "--disable-pip-version-check", "--target", str(site), str(src)], check=True, timeout=300)
    return tmp, os.pathsep.join(p for p in (str(site), os.environ.get("PYTHONPATH", "")) if p)


def _python(pythonpath: str, *args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": pythonpath, "OMP_NUM_THREADS": "1"}
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, timeout=600, env=env)


@pytest.mark.slow
def test_an_installed_memory_trains_evaluates_and_is_submitted_by_its_entry_point_name(installed):
    tmp, path = installed
    out = _python(path, "-c", SCRIPT, str(tmp), "leaky")
    assert out.returncode == 0, out.stderr[-3000:]
    res = json.loads(out.stdout.strip().splitlines()[-1])
    assert res == {**res, "agent": "leaky", "episodes": 1, "listed": True}
    entry = json.loads(open(res["entry"]).read())
    assert entry["agent"]["config"]["policy"]["memory"] == "leaky"
    # the trace holds the plugin's own gates
    trace = _python(path, "-c", "import sys; from tfp_bench.harness.memory_trace import load_traces; "
                    "t = load_traces(sys.argv[1])[0]; print(t.get('g').shape[1], t.get('tau') is not None)",
                    str(tmp / "run-leaky"))
    assert trace.stdout.split() == ["16", "True"], trace.stderr[-2000:]
    listed = _python(path, "-c", "from tfp_bench.cli import app; app()", "list")
    assert "leaky" in listed.stdout and "h <- a h" in listed.stdout


@pytest.mark.slow
def test_the_same_memory_by_its_target_and_the_memory_flag(installed):
    tmp, path = installed
    target = "leaky_memory:LeakyMemory"
    out = _python(path, "-c", SCRIPT, str(tmp), target)
    assert out.returncode == 0, out.stderr[-3000:]
    res = json.loads(out.stdout.strip().splitlines()[-1])
    assert res["agent"] == target and res["episodes"] == 1 and not res["listed"]
    # the CLI: --memory instead of --agent, in a fresh process, with the checkpoint it wrote
    cli = _python(path, "-c", "from tfp_bench.cli import app; app()", "eval", "--memory", target, "--env",
                  "TFP/ObjectSwap-v1", "--episodes", "1", "--checkpoint", res["ck"], "--out", str(tmp / "cli"))
    assert cli.returncode == 0, cli.stdout[-2000:] + cli.stderr[-2000:]
    again = json.loads((tmp / "cli" / "results.json").read_text())
    first = json.loads((tmp / f"run-{target.replace(':', '_')}" / "results.json").read_text())
    assert again["episodes"] == first["episodes"]  # the same episode either way
    bad = _python(path, "-c", "from tfp_bench.cli import app; app()", "eval", "--memory", "leaky_memory:NotAMemory",
                  "--env", "TFP/ObjectSwap-v1")
    assert bad.returncode == 2 and "neither a MemorySpec nor an nn.Module" in " ".join(bad.stdout.split())
    both = _python(path, "-c", "from tfp_bench.cli import app; app()", "eval", "--agent", "tfp", "--memory", target)
    assert both.returncode == 2 and "not both" in " ".join(both.stdout.split())


def test_unknown_memories_name_the_valid_ones():
    with pytest.raises(ValueError, match=r"unknown memory 'nope'; valid: tfp, tfp-no-dt, .*package.module:Class"):
        memory_spec("nope")
    with pytest.raises(ValueError, match="cannot import memory module 'no_such_pkg'"):
        spec_from_target("no_such_pkg:Memory")
    with pytest.raises(ValueError, match="has no attribute 'Nope'"):
        spec_from_target("tfp_bench.agents.memory:Nope")
    assert spec_from_target("tfp_bench.agents.memory:GRUMemory").uses_dt  # the default for a class
