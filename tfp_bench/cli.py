"""The ``tfp-bench`` command line: list, describe, collect, train, eval, run, compare, submit,
leaderboard, doctor. Defaults come from the config dataclasses (``ExecutorConfig``,
``TrainConfig``, ``EvalConfig``)."""

from __future__ import annotations

import importlib.metadata as md
import inspect
import os
import subprocess
import sys
from pathlib import Path

import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from tfp_bench.budgets import BUDGET_HELP, budget_label, get_budget
from tfp_bench.evaluation import EvalConfig
from tfp_bench.executor import SCHEDULES, ExecutorConfig
from tfp_bench.progress import make_progress
from tfp_bench.train_config import MODES, TrainConfig

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="tfp-bench: memory-dependent manipulation benchmarks.")
console = Console()

DEFAULT_ENV = "TFP/ObjectSwap-v0"
RUNS_DIR = Path("runs")
# the CLI's defaults are the config dataclasses' defaults (one place for each)
EXEC = ExecutorConfig()
TRAIN = TrainConfig()
EVAL_EPISODES = EvalConfig.__dataclass_fields__["episodes"].default
DEFAULT_BUDGET = "quick"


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
    from tfp_bench.agent import learned_agent_names

    return agent in learned_agent_names()


def _run_dir(agent: str, env_id: str, track: str, schedule: str, budget: str = DEFAULT_BUDGET,
             train_seed: int = TRAIN.seed) -> Path:
    """``runs/<agent>__<env>__<track>__<schedule>``, plus ``__<budget>__seed<k>`` for a learned agent."""
    name = f"{agent.replace(':', '_')}__{env_id.replace('/', '_')}__{track}__{schedule}"
    if _is_learned(agent):
        name += f"__{budget}__seed{train_seed}"
    return RUNS_DIR / name


def _evaluate(env_id: str, agent: str, track: str, episodes: int, executor: ExecutorConfig, workers: int,
              out: str = "", checkpoint: str = "", budget: str = DEFAULT_BUDGET, train_seed: int = TRAIN.seed):
    from tfp_bench.evaluation import evaluate, load_records

    options: dict = {"checkpoint": checkpoint} if checkpoint else {}
    if _is_learned(agent) and not checkpoint:
        options = {"budget": budget, "train_seed": train_seed}
    try:
        cfg = EvalConfig(env_id=env_id, agent=agent, track=track, episodes=episodes,
                         executor=executor, workers=workers, agent_options=options)
        out = Path(out) if out else _run_dir(agent, env_id, track, executor.schedule, budget, train_seed)
        already = len(load_records(out))
        with make_progress(console) as prog:
            task = prog.add_task(f"eval {agent} on {env_id}", total=episodes, completed=min(already, episodes),
                                 status=f"resumed {already}" if already else "")
            wins = [0]

            def tick(rec):
                wins[0] += rec["success"]
                prog.update(task, advance=1, status=f"new successes {wins[0]}")

            doc = evaluate(cfg, out, on_episode=tick)
    except ValueError as exc:
        _fail(str(exc))
    console.print(_results_table(doc))
    console.print(f"results: {out / 'results.json'}")
    return doc, out


EnvOpt = typer.Option(DEFAULT_ENV, "--env", help="environment id (see `tfp-bench list`)")
TrackOpt = typer.Option("state", "--track", help="obs mode (see `tfp-bench list`): state | rgb | state+rgb")
DeviceOpt = typer.Option("auto", "--device", help="training device: auto (CUDA when present) | cpu | cuda | cuda:N")
SchedOpt = typer.Option(EXEC.schedule, "--schedule", help=f"executor schedule: {' | '.join(SCHEDULES)}")
EpisodesOpt = typer.Option(EVAL_EPISODES, min=1, help=f"test episodes (the protocol needs {EVAL_EPISODES})")
BudgetOpt = typer.Option(DEFAULT_BUDGET, help=f"training budget of a learned agent: {BUDGET_HELP}")
TrainSeedOpt = typer.Option(TRAIN.seed, "--train-seed", help="training seed of a learned agent's checkpoint")


@app.command("eval")
def eval_(agent: str = typer.Option(..., "--agent", help="agent name or package.module:Class"),
          env_id: str = EnvOpt, track: str = TrackOpt,
          episodes: int = EpisodesOpt,
          schedule: str = SchedOpt, horizon: int = typer.Option(EXEC.horizon, min=1, help="chunk horizon H"),
          e_min: int = typer.Option(EXEC.e_min, min=1, help="fewest executed actions per query"),
          workers: int = typer.Option(EvalConfig.__dataclass_fields__["workers"].default, min=1,
                                      help="worker processes"),
          checkpoint: str = typer.Option("", help="weights of a learned agent (default: the checkpoint that "
                                         "`tfp-bench train` wrote for --budget and --train-seed)"),
          budget: str = BudgetOpt, train_seed: int = TrainSeedOpt,
          out: str = typer.Option("", help="run folder (default runs/<agent>__<env>__<track>__<schedule>...)")) -> None:
    """Evaluate an agent on the protocol's test seeds; resumable; writes results.json."""
    _evaluate(env_id, agent, track, episodes, _executor(schedule, horizon, e_min), workers, out, checkpoint,
              budget, train_seed)


def _dataset_dir(env_id: str, track: str, schedule: str, episodes: int) -> Path:
    return Path("data") / f"{env_id.replace('/', '_')}__{track}__{schedule}__{episodes}"


def _collect(env_id: str, episodes: int, track: str, schedule: str, dest: Path) -> dict:
    from tfp_bench.dataset import collect

    cfg_exec = _executor(schedule)
    try:
        with make_progress(console) as prog:
            task = prog.add_task(f"collect {env_id}", total=episodes, status="")
            meta = collect(env_id, episodes, dest, track, cfg_exec,
                           on_episode=lambda i, r: prog.update(task, advance=1, status=f"expert ok: {r['success']}"))
    except ValueError as exc:
        _fail(str(exc))
    console.print(f"{meta['episodes']} episodes, {meta['queries']} queries, expert success "
                  f"{meta['expert_success']}/{meta['episodes']} -> {dest} (sha256 {meta['sha256'][:12]})")
    return meta


def _train(agent: str, dataset: Path, out: Path, steps: int, mode: str, seed: int, device: str = "auto") -> Path:
    from tfp_bench.training import train

    try:
        cfg = TrainConfig(steps=steps, mode=mode, seed=seed, log_every=max(1, min(100, steps // 20)))
        with make_progress(console) as prog:
            task = prog.add_task(f"train {agent} ({mode})", total=steps, status="")
            path = train(dataset, agent, out, cfg, device=device, on_log=lambda e: prog.update(
                task, completed=e["step"], status=f"loss {e['loss']:.4f}  {e['chunks_per_s']:.0f} chunks/s"))
    except ValueError as exc:
        _fail(str(exc))
    console.print(f"checkpoint: {path}")
    return path


def _train_with_budget(agent: str, env_id: str, track: str, budget: str, out: Path, steps: int = 0,
                       mode: str = TRAIN.mode, seed: int = TRAIN.seed, device: str = "auto") -> Path:
    """Collect the budget's demos if they are missing, then train ``agent`` into ``out``."""
    b = get_budget(budget)
    data = _dataset_dir(env_id, track, EXEC.schedule, b.demos)
    if not (data / "meta.json").exists():
        _collect(env_id, b.demos, track, EXEC.schedule, data)
    return _train(agent, data, out, steps or b.steps, mode, seed, device)


def _check_training_args(agent: str, env_id: str, track: str, budget: str, device: str) -> None:
    """Fail before any collection or training starts when an argument is wrong."""
    from tfp_bench.agent import learned_agent_names
    from tfp_bench.envs import check_obs_mode
    from tfp_bench.training import resolve_device

    if agent not in learned_agent_names():
        _fail(f"unknown agent {agent!r} for training; valid: {', '.join(learned_agent_names())}")
    try:
        check_obs_mode(env_id, track)
        get_budget(budget)
        resolve_device(device)
    except ValueError as exc:
        _fail(str(exc))


def _set_aside(run_dir: Path) -> None:
    """Rename an existing run folder (episodes of an older checkpoint) so nothing is lost or mixed."""
    if not run_dir.exists():
        return
    n = 1
    while run_dir.with_name(f"{run_dir.name}.prev{n}").exists():
        n += 1
    dest = run_dir.with_name(f"{run_dir.name}.prev{n}")
    run_dir.rename(dest)
    console.print(f"earlier episodes of this agent (another checkpoint) moved to {dest}")


@app.command("train")
def train_(agent: str = typer.Option(..., "--agent", help="a learned agent (see `tfp-bench list`)"),
           env_id: str = EnvOpt, track: str = TrackOpt,
           budget: str = BudgetOpt,
           steps: int = typer.Option(0, min=0, help="override the budget's optimiser steps"),
           mode: str = typer.Option(TRAIN.mode, help=" | ".join(MODES)),
           seed: int = typer.Option(TRAIN.seed, help="training seed"),
           device: str = DeviceOpt,
           out: str = typer.Option("", help="checkpoint path (default checkpoints/<env>__<track>__<agent>__<budget>"
                                   "__seed<seed>.pt, where eval and run look for it)")) -> None:
    """Train a memory agent by imitation on the scripted expert's demos (collected if missing)."""
    from tfp_bench.checkpoint import default_path

    _check_training_args(agent, env_id, track, budget, device)
    path = Path(out) if out else default_path(agent, env_id, track, budget_label(budget, steps), seed)
    _train_with_budget(agent, env_id, track, budget, path, steps, mode, seed, device)


@app.command("run")
def run(agent: str = typer.Option("oracle", "--agent", help="agent name or package.module:Class"),
        env_id: str = EnvOpt, track: str = TrackOpt,
        episodes: int = EpisodesOpt,
        schedule: str = SchedOpt, workers: int = typer.Option(2, min=1, help="worker processes"),
        budget: str = BudgetOpt, train_seed: int = TrainSeedOpt,
        device: str = DeviceOpt,
        leaderboard_dir: str = typer.Option("", help="leaderboard folder (default: the repository's)")) -> None:
    """Collect demos and train if needed (learned agents), evaluate, write results, update the leaderboard."""
    from tfp_bench.checkpoint import find_checkpoint
    from tfp_bench.leaderboard import DEFAULT_DIR, SubmissionError, render, submit

    executor = _executor(schedule)
    if _is_learned(agent):
        _check_training_args(agent, env_id, track, budget, device)
        ck_path = find_checkpoint(agent, env_id, track, budget, train_seed)
        if not ck_path.exists():
            _train_with_budget(agent, env_id, track, budget, ck_path, seed=train_seed, device=device)
            # a run folder left from an earlier checkpoint at this path holds other episodes
            _set_aside(_run_dir(agent, env_id, track, schedule, budget, train_seed))
    doc, out = _evaluate(env_id, agent, track, episodes, executor, workers, budget=budget, train_seed=train_seed)
    root = Path(leaderboard_dir) if leaderboard_dir else DEFAULT_DIR
    try:
        dest = submit(out / "results.json", root)
    except SubmissionError as exc:
        console.print(f"[yellow]not added to the leaderboard:[/yellow]\n{escape(str(exc))}")
        return
    md_path, html_path = render(root)
    console.print(f"leaderboard entry: {dest}\nrendered: {md_path}, {html_path}")


@app.command("collect")
def collect_(env_id: str = EnvOpt, episodes: int = typer.Option(100, min=1, help="training-seed episodes"),
             track: str = TrackOpt, schedule: str = SchedOpt,
             out: str = typer.Option("", help="dataset folder (default data/<env>__<track>__<schedule>__<N>)")) -> None:
    """Collect scripted-expert demonstrations through the executor into a TensorDict memmap."""
    _collect(env_id, episodes, track, schedule, Path(out) if out else _dataset_dir(env_id, track, schedule, episodes))


@app.command("leaderboard")
def leaderboard_(root: str = typer.Option("", help="leaderboard folder (default: the repository's)")) -> None:
    """Render leaderboards/LEADERBOARD.md and leaderboards/index.html."""
    from tfp_bench.leaderboard import DEFAULT_DIR, render

    md_path, html_path = render(Path(root) if root else DEFAULT_DIR)
    console.print(f"rendered {md_path} and {html_path}")


@app.command("compare")
def compare_(results: list[str] = typer.Argument(..., help="results.json files of one env"),
             baseline: str = typer.Option("reactive", help="agent the differences are taken against")) -> None:
    """Print a markdown table: success, Wilson 95% CI, difference to a baseline, failure tags."""
    from tfp_bench.compare import comparison_table, load_results

    try:
        print(comparison_table(load_results(results), baseline))
    except ValueError as exc:
        _fail(str(exc))


@app.command("submit")
def submit_(results: str = typer.Argument(..., help="path of a results.json"),
            root: str = typer.Option("", help="leaderboard folder (default: the repository's)")) -> None:
    """Validate a results file and add it to the leaderboard (every problem is listed)."""
    from tfp_bench.leaderboard import DEFAULT_DIR, SubmissionError, render, submit

    dest_root = Path(root) if root else DEFAULT_DIR
    try:
        dest = submit(results, dest_root)
    except SubmissionError as exc:
        console.print(f"[red]rejected[/red] {escape(results)}:")
        for q in exc.problems:
            console.print(f"  - {escape(q)}")
        raise typer.Exit(1)
    render(dest_root)
    console.print(f"accepted -> {dest}")


@app.command("list")
def list_() -> None:
    """List environments, agents (with their memories) and executor schedules."""
    from tfp_bench.agent import available_agents
    from tfp_bench.agents.memory import MEMORIES
    from tfp_bench.envs import TASKS

    table = Table(title="environments (`tfp-bench describe ID` prints a task's description)")
    for col in ("id", "simulator", "max steps", "action", "obs modes"):
        table.add_column(col, no_wrap=col == "id", overflow="fold")
    for spec in TASKS.values():
        table.add_row(spec.id, spec.simulator, str(spec.max_episode_steps), spec.action_kind, ", ".join(spec.obs_modes))
    console.print(table)
    agents = Table(title="agents")
    for col in ("name", "built by", "memory"):
        agents.add_column(col, no_wrap=col == "name", overflow="fold")
    for name, target in sorted(available_agents().items()):
        mem = MEMORIES.get(name)
        agents.add_row(name, escape(target), "" if mem is None else
                       f"{mem.summary} ({'reads dt' if mem.uses_dt else 'ignores dt'})")
    console.print(agents)
    console.print(f"schedules: {', '.join(SCHEDULES)}")


@app.command("describe")
def describe(env_id: str = typer.Argument(..., help="environment id (see `tfp-bench list`)")) -> None:
    """Print a task's description: its class docstring (task, randomizations, success, memory)."""
    from tfp_bench.envs import SIMULATORS, task_spec

    try:
        spec = task_spec(env_id)
        cls = spec.env_class()
    except ValueError as exc:
        _fail(str(exc))
    except ImportError as exc:
        extra = SIMULATORS[spec.simulator].extra
        _fail(f"{env_id} needs the {spec.simulator} simulator ({exc})"
              + (f"; pip install -e '.[{extra}]'" if extra else ""))
    print(f"{spec.id}  ({spec.simulator}; {spec.max_episode_steps} steps; obs modes {', '.join(spec.obs_modes)}; "
          f"{spec.entry_point})\n")
    print(inspect.getdoc(cls) or "(no docstring)")


def _probe(code: str) -> tuple[bool, str]:
    try:
        r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    except subprocess.TimeoutExpired:
        return False, "timed out"
    return r.returncode == 0, (r.stdout.strip() or r.stderr.strip().splitlines()[-1:] or [""])[-1]


@app.command("doctor")
def doctor() -> None:
    """Report rendering backends, the Vulkan device, versions, and what to do when something is missing."""
    from tfp_bench.envs import rendering

    table = Table(title="tfp-bench doctor")
    for col in ("check", "result", "hint"):
        table.add_column(col)
    ok = True
    backend = rendering.GL_BACKEND or os.environ.get("MUJOCO_GL")
    good, msg = _probe("import tfp_bench, gymnasium as gym; e = gym.make('TFP/ObjectSwap-v0', obs_mode='rgb', "
                       "image_size=(32, 32)); o, _ = e.reset(seed=0); print(o['front_rgb'].shape)")
    table.add_row("MuJoCo rendering", f"ok ({backend})" if good else f"failed ({backend}): {escape(msg)}",
                  "" if good else "apt-get install libegl1 libgl1-mesa-dri libosmesa6, or set MUJOCO_GL=egl|osmesa")
    ok &= good
    from tfp_bench.envs.shell_game.vulkan import HOW_TO_FIX, vulkan_device
    good, msg = vulkan_device()
    table.add_row("Vulkan device (SAPIEN)", f"ok: {escape(msg)}" if good else f"none: {escape(msg)}",
                  "" if good else escape(f"TFP/ShellGameTouch-v0 needs it. {HOW_TO_FIX}"))
    if good:
        good, msg = _probe("import tfp_bench, gymnasium as gym; e = gym.make('TFP/ShellGameTouch-v0'); "
                           "o, _ = e.reset(seed=0); print(o['proprio'].shape)")
        table.add_row("ManiSkill (ShellGameTouch)", "ok" if good else f"failed: {escape(msg)}",
                      "" if good else "pip install -e '.[maniskill]'")
    for pkg in ("tfp-bench", "torch", "torchrl", "tensordict", "gymnasium", "mujoco", "numpy", "mani-skill", "sapien"):
        try:
            table.add_row(pkg, md.version(pkg), "")
        except md.PackageNotFoundError:
            hint = "pip install -e '.[maniskill]'" if pkg in ("mani-skill", "sapien") else "bash scripts/setup.sh"
            table.add_row(pkg, "not installed", escape(hint))
    console.print(table)
    if not ok:
        raise typer.Exit(1)


if __name__ == "__main__":
    app()
