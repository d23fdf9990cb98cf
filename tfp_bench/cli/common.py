"""What every command shares: the Typer app, the console, the outputs base (``--outputs``),
the options, and the checks that make a wrong argument fail before any work starts."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from tfp_bench.budgets import BUDGET_HELP
from tfp_bench.evaluation import EvalConfig
from tfp_bench.executor import SCHEDULES, ExecutorConfig
from tfp_bench.outputs import Outputs, check_writable_dir
from tfp_bench.train_config import TrainConfig

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="tfp-bench: memory-dependent manipulation benchmarks.")
console = Console()

#: what a command runs on when no --env is given: the task where a belief in physical time
#: is what succeeds under irregular queries, so that `tfp-bench run --agent tfp` on its
#: defaults shows memory at work in minutes (README: what to expect)
DEFAULT_ENV = "TFP/OccludedIntercept-v0"
OUT = Outputs()  # set by the --outputs option of every invocation (see ``outputs.py``)
# the CLI's defaults are the config dataclasses' defaults (one place for each)
EXEC = ExecutorConfig()
TRAIN = TrainConfig()
EVAL_EPISODES = EvalConfig.__dataclass_fields__["episodes"].default
DEFAULT_BUDGET = "standard"


@app.callback()
def main(outputs: str = typer.Option(".", "--outputs", envvar="TFP_BENCH_OUTPUTS",
                                     help="base folder of every output (data/, checkpoints/, runs/, leaderboards/); "
                                          "default: the working directory")) -> None:
    """tfp-bench: memory-dependent manipulation benchmarks. Outputs go under the working
    directory (or --outputs DIR): data/, checkpoints/, runs/, leaderboards/."""
    global OUT
    OUT = Outputs(Path(outputs))


def _fail(msg: str) -> None:
    console.print(f"[red]error:[/red] {escape(msg)}")
    raise typer.Exit(2)


def _executor(schedule: str, horizon: int = EXEC.horizon, e_min: int = EXEC.e_min) -> ExecutorConfig:
    try:
        return ExecutorConfig(schedule=schedule, horizon=horizon, e_min=e_min)
    except ValueError as exc:
        _fail(str(exc))


def _results_table(doc: dict) -> Table:
    s = doc["summary"]
    table = Table(title=f"{doc['agent']['name']} on {doc['env']['id']} ({doc['track']} track)")
    for col in ("episodes", "success", "rate %", "Wilson 95% CI %", "executor", "mean dt (s)", "failures"):
        table.add_column(col)
    tags: dict[str, int] = {}
    for e in doc["episodes"]:
        if e["failure_tag"]:
            tags[e["failure_tag"]] = tags.get(e["failure_tag"], 0) + 1
    dt = sum(e["dt_mean"] for e in doc["episodes"]) / len(doc["episodes"])
    table.add_row(str(s["episodes"]), str(s["successes"]), f"{100 * s['success_rate']:.1f}",
                  f"[{100 * s['wilson95'][0]:.1f}, {100 * s['wilson95'][1]:.1f}]",
                  doc["executor"]["schedule"], f"{dt:.3f}",
                  ", ".join(f"{k}: {v}" for k, v in sorted(tags.items())) or "-")
    return table


def _is_learned(agent: str) -> bool:
    from tfp_bench.agent import is_learned

    return is_learned(agent)


def _run_dir(agent: str, env_id: str, track: str, schedule: str, budget: str = DEFAULT_BUDGET,
             train_seed: int = TRAIN.seed, noise_scale: float | None = None, perturbation: str | None = None,
             outputs: Outputs | None = None) -> Path:
    """The run folder ``run``/``eval`` use by default, under ``outputs`` (default: this
    invocation's ``--outputs``)."""
    training = None
    if _is_learned(agent):
        training = f"{budget}__seed{train_seed}" + ("" if noise_scale is None else f"__noise{noise_scale:g}")
    path = (outputs or OUT).run_dir(agent, env_id, track, schedule, training)
    return path if perturbation is None else path.with_name(f"{path.name}__{perturbation.replace(':', '-')}")


def _agent_options(agent: str, checkpoint: str, budget: str | None, train_seed: int,
                   noise_scale: float | None = None) -> dict:
    """What an agent is given to find its weights (and, for a learned agent, its sampling
    noise scale); a flag the agent has no use for is an error, not silently ignored."""
    from tfp_bench.agent import check_agent_class, resolve_agent

    try:
        cls = check_agent_class(agent, resolve_agent(agent))
    except ValueError as exc:
        _fail(str(exc))
    if checkpoint and not cls.uses_checkpoint:
        _fail(f"--checkpoint given, but agent {agent!r} loads no checkpoint (its class sets uses_checkpoint = False)")
    if not _is_learned(agent):
        if budget is not None or train_seed != TRAIN.seed:
            _fail(f"--budget/--train-seed given, but agent {agent!r} is not a built-in learned agent "
                  "(they name the checkpoint `tfp-bench train` wrote)")
        if noise_scale is not None:
            _fail(f"--noise-scale given, but agent {agent!r} is not a built-in learned agent (it scales their "
                  "flow sampling noise)")
        return {"checkpoint": checkpoint} if checkpoint else {}
    extra = {} if noise_scale is None else {"noise_scale": float(noise_scale)}
    if checkpoint:
        return {"checkpoint": checkpoint, **extra}
    return {"budget": budget or DEFAULT_BUDGET, "train_seed": train_seed, "checkpoint_dir": str(OUT.checkpoints),
            **extra}


EnvOpt = typer.Option(DEFAULT_ENV, "--env", help="environment id (see `tfp-bench list`)")
TrackOpt = typer.Option("state", "--track", help="obs mode (see `tfp-bench list`): state | rgb | state+rgb")
DeviceOpt = typer.Option("auto", "--device", help="training device: auto (CUDA when present) | cpu | cuda | cuda:N")
SchedOpt = typer.Option(EXEC.schedule, "--schedule", help=f"executor schedule: {' | '.join(SCHEDULES)}")
EpisodesOpt = typer.Option(EVAL_EPISODES, min=1, help=f"test episodes (the protocol needs {EVAL_EPISODES})")
BudgetOpt = typer.Option(None, help=f"training budget of a learned agent (default {DEFAULT_BUDGET}): {BUDGET_HELP}")
TrainSeedOpt = typer.Option(TRAIN.seed, "--train-seed", help="training seed of a learned agent's checkpoint")
NoiseOpt = typer.Option(None, "--noise-scale", min=0.0, help="learned agents: scale of the flow sampler's initial "
                        "noise (default 1, sampling the learned distribution; 0 integrates from its mean: one "
                        "central chunk); recorded in the results when not 1")
MemoryOpt = typer.Option("", "--memory", help="a memory from another package, package.module:Class (an nn.Module "
                         "with step(x, h, dt) -> h, built as Class(d_x, d_h)): the shared policy with that memory, "
                         "named by the target; instead of --agent")
RecordMemoryOpt = typer.Option(False, "--record-memory", help="write each episode's memory trace (belief, gates, "
                               "the env's privileged events) into the run folder, for `tfp-bench analyze`")
VideoOpt = typer.Option(0, "--video", min=0, help="film the first N test episodes into <run folder>/videos/<seed>.mp4")
PerturbOpt = typer.Option([], "--perturb", help="run under a perturbation DIM:LEVEL (DIM: camera | robot | "
                          "language | light | background | noise | layout; LEVEL 1-5); repeat it, or give a comma "
                          "list, for a sweep (one run each)")



def _leaderboard_root(root: str, must_exist: bool) -> Path:
    """The leaderboard folder: ``root``, or ``leaderboards`` under the outputs base."""
    path = Path(root) if root else OUT.leaderboards
    if path.exists() and not path.is_dir():
        _fail(f"leaderboard folder {path} is a file; give a folder (--root / --leaderboard-dir)")
    if must_exist and not path.is_dir():
        _fail(f"no leaderboard folder at {path}: run in a folder that has leaderboards/ (the repository), "
              "or pass --root DIR")
    try:
        check_writable_dir(path, "leaderboard folder")
    except ValueError as exc:
        _fail(str(exc))
    return path


def _agent_or_memory(agent: str, memory: str, default: str = "") -> str:
    """The agent a command runs: ``--agent``, or the learned agent of ``--memory``'s target."""
    if not memory:
        if not agent:
            _fail("give --agent NAME (see `tfp-bench list`) or --memory package.module:Class")
        return agent
    if agent and agent != default:
        _fail(f"give --agent or --memory, not both (got --agent {agent!r} and --memory {memory!r})")
    from tfp_bench.agents.memory import spec_from_target

    try:
        spec_from_target(memory)
    except ValueError as exc:
        _fail(f"--memory: {exc}")
    return memory
