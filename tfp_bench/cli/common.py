"""What every command shares: the Typer app, the console, the outputs base (``--outputs``),
the options, and the checks that make a wrong argument fail before any work starts."""

from __future__ import annotations

from pathlib import Path
from typing import NoReturn

import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from tfp_bench.core.budgets import BUDGET_HELP, DEFAULT_BUDGET
from tfp_bench.core.schedules import SCHEDULES
from tfp_bench.core.seeds import MAX_TEST_EPISODES
from tfp_bench.envs.perturbation import DIMENSIONS
from tfp_bench.harness.eval_config import EvalConfig
from tfp_bench.harness.executor import ExecutorConfig
from tfp_bench.pipeline.outputs import Outputs, check_writable_dir
from tfp_bench.pipeline.spec import DEFAULT_ENV
from tfp_bench.training.config import TrainConfig

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="tfp-bench: memory-dependent manipulation benchmarks.")
console = Console()

OUT = Outputs()  # set by the --outputs option of every invocation (see ``outputs.py``)
# the CLI's defaults are the config dataclasses' defaults (one place for each)
EXEC = ExecutorConfig()
TRAIN = TrainConfig()
EVAL_EPISODES = EvalConfig.episodes


@app.callback()
def main(outputs: str = typer.Option(".", "--outputs", envvar="TFP_BENCH_OUTPUTS",
                                     help="base folder of every output (data/, checkpoints/, runs/, leaderboards/); "
                                          "default: the working directory")) -> None:
    """tfp-bench: memory-dependent manipulation benchmarks. Outputs go under the working
    directory (or --outputs DIR): data/, checkpoints/, runs/, leaderboards/."""
    global OUT
    OUT = Outputs(Path(outputs))


def fail(msg: str) -> NoReturn:
    """Print ``msg`` as an error and exit with status 2 (a wrong argument)."""
    console.print(f"[red]error:[/red] {escape(msg)}")
    raise typer.Exit(2)


def results_table(doc: dict) -> Table:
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


EnvOpt = typer.Option(DEFAULT_ENV, "--env", help="environment id (see `tfp-bench list`)")
TrackOpt = typer.Option("state", "--track", help="obs mode (see `tfp-bench list`): state | rgb | state+rgb")
DeviceOpt = typer.Option("auto", "--device", help="training device: auto (CUDA when present) | cpu | cuda | cuda:N")
SchedOpt = typer.Option(EXEC.schedule, "--schedule", help=f"executor schedule: {' | '.join(SCHEDULES)}")
EpisodesOpt = typer.Option(EVAL_EPISODES, min=1, max=MAX_TEST_EPISODES,
                           help=f"test episodes (the protocol needs {EVAL_EPISODES}; at most {MAX_TEST_EPISODES})")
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
PerturbOpt = typer.Option([], "--perturb", help=f"run under a perturbation DIM:LEVEL (DIM: {' | '.join(DIMENSIONS)}; "
                          "LEVEL 1-5; `tfp-bench describe` says which a task takes); repeat it, or give a comma "
                          "list, for a sweep (one run each)")



def leaderboard_root(root: str, must_exist: bool) -> Path:
    """The leaderboard folder: ``root``, or ``leaderboards`` under the outputs base."""
    path = Path(root) if root else OUT.leaderboards
    if path.exists() and not path.is_dir():
        fail(f"leaderboard folder {path} is a file; give a folder (--root / --leaderboard-dir)")
    if must_exist and not path.is_dir():
        fail(f"no leaderboard folder at {path}: run in a folder that has leaderboards/ (the repository), "
              "or pass --root DIR")
    try:
        check_writable_dir(path, "leaderboard folder")
    except ValueError as exc:
        fail(str(exc))
    return path
