"""The ``tfp-bench`` command line: run, eval, collect, leaderboard, submit, list, doctor."""

from __future__ import annotations

import importlib.metadata as md
import json
import os
import subprocess
import sys
from pathlib import Path

import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from tfp_bench.budgets import BUDGET_HELP, budget_mismatch, get_budget
from tfp_bench.progress import make_progress

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="tfp-bench: memory-dependent manipulation benchmarks.")
console = Console()

DEFAULT_ENV = "TFP/ObjectSwap-v0"
RUNS_DIR = Path("runs")


def _fail(msg: str) -> None:
    console.print(f"[red]error:[/red] {escape(msg)}")
    raise typer.Exit(2)


def _executor(schedule: str, horizon: int, e_min: int):
    from tfp_bench.executor import ExecutorConfig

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


def _run_dir(agent: str, env_id: str, track: str, schedule: str) -> Path:
    return RUNS_DIR / f"{agent.replace(':', '_')}__{env_id.replace('/', '_')}__{track}__{schedule}"


def _evaluate(env_id, agent, track, episodes, schedule, horizon, e_min, workers, out, checkpoint=""):
    from tfp_bench.evaluation import EvalConfig, evaluate, load_records

    cfg_exec = _executor(schedule, horizon, e_min)
    try:
        cfg = EvalConfig(env_id=env_id, agent=agent, track=track, episodes=episodes,
                         executor=cfg_exec, workers=workers,
                         agent_options={"checkpoint": checkpoint} if checkpoint else {})
        out = Path(out) if out else _run_dir(agent, env_id, track, schedule)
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
TrackOpt = typer.Option("state", "--track", help="obs mode: state | rgb | state+rgb")
DeviceOpt = typer.Option("auto", "--device", help="training device: auto (CUDA when present) | cpu | cuda | cuda:N")
SchedOpt = typer.Option("adaptive", "--schedule", help="executor schedule: full | adaptive | random | jitter")


@app.command("eval")
def eval_(agent: str = typer.Option(..., "--agent", help="agent name or package.module:Class"),
          env_id: str = EnvOpt, track: str = TrackOpt,
          episodes: int = typer.Option(100, min=1, help="test episodes (the protocol needs 100)"),
          schedule: str = SchedOpt, horizon: int = typer.Option(10, min=1, help="chunk horizon H"),
          e_min: int = typer.Option(3, min=1, help="fewest executed actions per query"),
          workers: int = typer.Option(1, min=1, help="worker processes"),
          checkpoint: str = typer.Option("", help="weights of a learned agent (default checkpoints/...)"),
          out: str = typer.Option("", help="run folder (default runs/<agent>__<env>__<track>__<schedule>)")) -> None:
    """Evaluate an agent on the protocol's test seeds; resumable; writes results.json."""
    _evaluate(env_id, agent, track, episodes, schedule, horizon, e_min, workers, out, checkpoint)


def _dataset_dir(env_id: str, track: str, schedule: str, episodes: int) -> Path:
    return Path("data") / f"{env_id.replace('/', '_')}__{track}__{schedule}__{episodes}"


def _collect(env_id: str, episodes: int, track: str, schedule: str, dest: Path) -> dict:
    from tfp_bench.dataset import collect

    cfg_exec = _executor(schedule, 10, 3)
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
    from tfp_bench.training import TrainConfig, train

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


LEARNED = ("tfp", "tfp-no-dt", "gru", "s4d", "fixed-decay", "reactive")


def _train_with_budget(agent: str, env_id: str, track: str, budget: str, out: Path, steps: int = 0,
                       mode: str = "eatb", seed: int = 0, device: str = "auto") -> Path:
    """Collect the budget's demos if they are missing, then train ``agent`` into ``out``."""
    try:
        b = get_budget(budget)
    except ValueError as exc:
        _fail(str(exc))
    data = _dataset_dir(env_id, track, "adaptive", b.demos)
    if not (data / "meta.json").exists():
        _collect(env_id, b.demos, track, "adaptive", data)
    return _train(agent, data, out, steps or b.steps, mode, seed, device)


def _check_device(device: str) -> None:
    from tfp_bench.training import resolve_device

    try:
        resolve_device(device)
    except ValueError as exc:
        _fail(str(exc))


def _check_budget(ck_path: Path, env_id: str, track: str, budget: str) -> None:
    """Fail unless the checkpoint was trained with the budget (see ``budget_mismatch``)."""
    from tfp_bench.checkpoint import load_checkpoint

    try:
        meta = _dataset_dir(env_id, track, "adaptive", get_budget(budget).demos) / "meta.json"
        ck = load_checkpoint(ck_path, env_id=env_id, track=track)
        why = budget_mismatch(ck, budget, json.loads(meta.read_text())["sha256"] if meta.exists() else None)
    except ValueError as exc:
        _fail(str(exc))
    if why:
        _fail(f"{ck_path} {why}; delete it to retrain, or train elsewhere with `tfp-bench train --budget ... "
              "--out PATH` and evaluate with `tfp-bench eval --checkpoint PATH`")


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
def train_(agent: str = typer.Option(..., "--agent", help=f"one of {', '.join(LEARNED)}"),
           env_id: str = EnvOpt, track: str = TrackOpt,
           budget: str = typer.Option("quick", help=BUDGET_HELP),
           steps: int = typer.Option(0, min=0, help="override the budget's optimiser steps"),
           mode: str = typer.Option("eatb", help="eatb | shuffled | full-episode"),
           seed: int = typer.Option(0, help="training seed"),
           device: str = DeviceOpt,
           out: str = typer.Option("", help="checkpoint path (default checkpoints/<env>__<track>__<agent>.pt)")) -> None:
    """Train a memory agent by imitation on the scripted expert's demos (collected if missing)."""
    from tfp_bench.checkpoint import default_path

    if agent not in LEARNED:
        _fail(f"unknown agent {agent!r} for training; valid: {', '.join(LEARNED)}")
    _check_device(device)
    _train_with_budget(agent, env_id, track, budget, Path(out) if out else default_path(agent, env_id, track),
                       steps, mode, seed, device)


@app.command("run")
def run(agent: str = typer.Option("oracle", "--agent", help="agent name or package.module:Class"),
        env_id: str = EnvOpt, track: str = TrackOpt,
        episodes: int = typer.Option(100, min=1, help="test episodes (the protocol needs 100)"),
        schedule: str = SchedOpt, workers: int = typer.Option(2, min=1, help="worker processes"),
        budget: str = typer.Option("", help=f"training budget for learned agents (default quick): {BUDGET_HELP}; "
                                   "given explicitly, an existing checkpoint must have been trained with it"),
        device: str = DeviceOpt,
        leaderboard_dir: str = typer.Option("", help="leaderboard folder (default: the repository's)")) -> None:
    """Collect demos and train if needed (learned agents), evaluate, write results, update the leaderboard."""
    from tfp_bench.checkpoint import default_path
    from tfp_bench.leaderboard import DEFAULT_DIR, SubmissionError, render, submit

    if agent in LEARNED:
        _check_device(device)
        ck_path = default_path(agent, env_id, track)
        if not ck_path.exists():
            _train_with_budget(agent, env_id, track, budget or "quick", ck_path, device=device)
            _set_aside(_run_dir(agent, env_id, track, schedule))  # its episodes came from another checkpoint
        elif budget:
            _check_budget(ck_path, env_id, track, budget)
    doc, out = _evaluate(env_id, agent, track, episodes, schedule, 10, 3, workers, "")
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
    """List environments, agents and executor schedules."""
    from tfp_bench.agent import available_agents
    from tfp_bench.envs import ENV_IDS, MAX_EPISODE_STEPS
    from tfp_bench.envs.a1.base import OBS_MODES
    from tfp_bench.executor import SCHEDULES

    table = Table(title="environments")
    for col in ("id", "max steps", "obs modes"):
        table.add_column(col)
    for env_id in ENV_IDS:
        table.add_row(env_id, str(MAX_EPISODE_STEPS[env_id]), ", ".join(OBS_MODES))
    console.print(table)
    agents = Table(title="agents")
    agents.add_column("name")
    agents.add_column("class")
    for name, target in sorted(available_agents().items()):
        agents.add_row(name, target)
    console.print(agents)
    console.print(f"schedules: {', '.join(SCHEDULES)}")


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
