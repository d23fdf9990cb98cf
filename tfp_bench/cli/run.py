"""The commands that produce: collect demonstrations, train, evaluate, and ``run`` (all of
them as needed, then the leaderboard)."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.markup import escape

from tfp_bench.budgets import budget_label, get_budget
from tfp_bench.evaluation import EvalConfig
from tfp_bench.executor import ExecutorConfig
from tfp_bench.outputs import check_writable_dir
from tfp_bench.progress import make_progress
from tfp_bench.train_config import MODES, TrainConfig

from . import common

RUN_WORKERS = 2  # `run` is the one-command path: it uses both cores of a laptop-class machine
from .common import (DEFAULT_BUDGET, EXEC, TRAIN, BudgetOpt, DeviceOpt, EnvOpt, EpisodesOpt, MemoryOpt, NoiseOpt,
                     PerturbOpt, RecordMemoryOpt, SchedOpt, TrackOpt, TrainSeedOpt, VideoOpt, _agent_options,
                     _agent_or_memory, _executor, _fail, _is_learned, _leaderboard_root, _results_table, _run_dir,
                     app, console)


def _evaluate(env_id: str, agent: str, track: str, episodes: int, executor: ExecutorConfig, workers: int,
              out: str = "", checkpoint: str = "", budget: str | None = None, train_seed: int = TRAIN.seed,
              noise_scale: float | None = None, perturbation: str | None = None, record_memory: bool = False,
              video: int = 0, remote: str = "", remote_timeout: float | None = None):
    from tfp_bench.evaluation import evaluate, load_records

    options = _agent_options(agent, checkpoint, budget, train_seed, noise_scale)
    options.update(_remote_options(agent, remote, remote_timeout))
    try:
        cfg = EvalConfig(env_id=env_id, agent=agent, track=track, episodes=episodes,
                         executor=executor, workers=workers, agent_options=options, perturbation=perturbation,
                         record_memory=record_memory, video=video)
        out = Path(out) if out else _run_dir(agent, env_id, track, executor.schedule, budget or DEFAULT_BUDGET,
                                             train_seed, noise_scale, cfg.perturbation)
        check_writable_dir(out, "--out")
        already = len(load_records(out))
        with make_progress(console) as prog:
            under = f" under {cfg.perturbation}" if cfg.perturbation else ""
            task = prog.add_task(f"eval {agent} on {env_id}{under}", total=episodes, completed=min(already, episodes),
                                 status=f"resumed {already}" if already else "")
            wins = [0]

            def tick(rec):
                wins[0] += rec["success"]
                prog.update(task, advance=1, status=f"new successes {wins[0]}")

            doc = evaluate(cfg, out, on_episode=tick)
    except ValueError as exc:
        _fail(str(exc))
    except KeyboardInterrupt as exc:  # Ctrl-C, or SIGTERM (``workers.Terminated``)
        from tfp_bench.evaluation import load_records
        from tfp_bench.workers import Terminated

        console.print(f"stopped: {len(load_records(out))} episode(s) kept in {out}; run the same command to resume")
        raise typer.Exit(143 if isinstance(exc, Terminated) else 130)
    console.print(_results_table(doc))
    console.print(f"results: {out / 'results.json'}")
    return doc, out


@app.command("eval")
def eval_(agent: str = typer.Option("", "--agent", help="agent name or package.module:Class"),
          memory: str = MemoryOpt,
          env_id: str = EnvOpt, track: str = TrackOpt,
          episodes: int = EpisodesOpt,
          schedule: str = SchedOpt, horizon: int = typer.Option(EXEC.horizon, min=1, help="chunk horizon H"),
          e_min: int = typer.Option(EXEC.e_min, min=1, help="fewest executed actions per query"),
          workers: int = typer.Option(EvalConfig.__dataclass_fields__["workers"].default, min=1,
                                      help="worker processes"),
          checkpoint: str = typer.Option("", help="weights of a learned agent (default: the checkpoint that "
                                         "`tfp-bench train` wrote for --budget and --train-seed)"),
          budget: str | None = BudgetOpt, train_seed: int = TrainSeedOpt, noise_scale: float | None = NoiseOpt,
          perturb: list[str] = PerturbOpt, record_memory: bool = RecordMemoryOpt, video: int = VideoOpt,
          remote: str = typer.Option("", "--remote", help="with --agent remote: the policy server's ws://host:port "
                                     "(`tfp-bench serve`)"),
          remote_timeout: float = typer.Option(None, "--remote-timeout", min=0.001, help="seconds to wait for the "
                                               "policy server (default 30)"),
          out: str = typer.Option("", help="run folder (default runs/<agent>__<env>__<track>__<schedule>...)")) -> None:
    """Evaluate an agent on the protocol's test seeds; resumable; writes results.json (one
    run per --perturb, clean without)."""
    agent = _agent_or_memory(agent, memory)
    conditions = _perturbations(perturb)
    if out and len(conditions) > 1:
        _fail("--out names one run folder; give one --perturb with it, or leave --out out for a sweep")
    for p in conditions:
        _evaluate(env_id, agent, track, episodes, _executor(schedule, horizon, e_min), workers, out, checkpoint,
                  budget, train_seed, noise_scale, p, record_memory, video, remote, remote_timeout)


def _remote_options(agent: str, remote: str, timeout: float | None) -> dict:
    """``--remote``/``--remote-timeout`` as the remote agent's options (an error for another agent)."""
    if agent != "remote":
        if remote or timeout is not None:
            _fail(f"--remote and --remote-timeout are for --agent remote, got --agent {agent!r}")
        return {}
    if not remote:
        _fail("--agent remote needs --remote ws://host:port (a running `tfp-bench serve`)")
    return {"remote": remote, **({} if timeout is None else {"timeout": float(timeout)})}


@app.command("serve")
def serve_(agent: str = typer.Option("", "--agent", help="the agent to serve (see `tfp-bench list`)"),
           memory: str = MemoryOpt,
           checkpoint: str = typer.Option("", help="weights of a learned agent (default: the checkpoint that "
                                          "`tfp-bench train` wrote for --budget and --train-seed, found by the "
                                          "client's env and track)"),
           budget: str | None = BudgetOpt, train_seed: int = TrainSeedOpt, noise_scale: float | None = NoiseOpt,
           host: str = typer.Option("127.0.0.1", help="address to listen on"),
           port: int = typer.Option(8000, min=0, max=65535, help="port (0: any free one, printed)")) -> None:
    """Serve an agent over a websocket (openpi-style msgpack), for `eval --agent remote
    --remote ws://HOST:PORT` on other machines; one agent per connection."""
    from tfp_bench.policy_server import serve

    agent = _agent_or_memory(agent, memory)
    if agent == "remote":
        _fail("the remote agent cannot be served (it is the client)")
    options = _agent_options(agent, checkpoint, budget, train_seed, noise_scale)
    try:
        serve(agent, options, host, port, ready=lambda url: print(f"serving {agent} on {url}", flush=True))
    except OSError as exc:
        _fail(f"cannot listen on {host}:{port}: {exc}")


def _perturbations(values: list[str]) -> list[str | None]:
    """The conditions of ``--perturb`` (each ``DIM:LEVEL``, or a comma list of them), in
    order, duplicates dropped; ``[None]`` (clean) without the flag."""
    from tfp_bench.envs.perturbation import parse_perturbation

    out: list[str | None] = []
    for v in values or []:
        for part in v.split(","):
            try:
                name = parse_perturbation(part.strip()).name
            except ValueError as exc:
                _fail(f"--perturb: {exc}")
            if name not in out:
                out.append(name)
    return out or [None]


def _dataset_dir(env_id: str, track: str, schedule: str, episodes: int) -> Path:
    return common.OUT.dataset_dir(env_id, track, schedule, episodes)


def _collect(env_id: str, episodes: int, track: str, schedule: str, dest: Path) -> dict:
    from tfp_bench.dataset import collect
    from tfp_bench.executor import demo_schedules

    try:
        schedules = demo_schedules(schedule)
    except ValueError as exc:
        _fail(str(exc))
    cfg_exec = _executor(schedules[0])
    try:
        with make_progress(console) as prog:
            task = prog.add_task(f"collect {env_id}", total=episodes, status="")
            meta = collect(env_id, episodes, dest, track, cfg_exec, schedules=schedules,
                           on_episode=lambda i, r: prog.update(task, advance=1, status=f"expert ok: {r['success']}"))
    except ValueError as exc:
        _fail(str(exc))
    console.print(f"{meta['episodes']} episodes, {meta['queries']} queries, expert success "
                  f"{meta['expert_success']}/{meta['episodes']} -> {dest} (sha256 {meta['sha256'][:12]})")
    return meta


def _convert(env_id: str, track: str, files: list[str], dest: Path) -> dict:
    from tfp_bench.hdf5_demos import convert_hdf5

    try:
        meta = convert_hdf5(files, env_id, dest, track)
    except ValueError as exc:
        _fail(str(exc))
    bad = [f"{d['file']}:{d['demo']}" for d in meta["source"]["demos"]
           if d["recorded_success"] is not None and d["recorded_success"] != d["replay_success"]]
    console.print(f"{meta['episodes']} demonstrations, {meta['queries']} queries, replayed successfully "
                  f"{meta['expert_success']}/{meta['episodes']} -> {dest} (sha256 {meta['sha256'][:12]})")
    if bad:
        console.print(f"[yellow]replay disagrees with the recording for {len(bad)}: {', '.join(bad[:10])}[/yellow]")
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
    """Collect the budget's demos (under the task's demo schedule) if they are missing, then
    train ``agent`` into ``out``."""
    from tfp_bench.envs import task_spec

    b = get_budget(budget)
    schedule = task_spec(env_id).demo_schedule
    data = _dataset_dir(env_id, track, schedule, b.demos)
    if not (data / "meta.json").exists():
        _collect(env_id, b.demos, track, schedule, data)
    return _train(agent, data, out, steps or b.steps, mode, seed, device)


def _check_training_args(agent: str, env_id: str, track: str, budget: str | None, device: str) -> str:
    """Fail before any collection or training starts when an argument is wrong."""
    from tfp_bench.agent import learned_agent_names
    from tfp_bench.envs import check_obs_mode
    from tfp_bench.training import resolve_device

    if not _is_learned(agent):
        _fail(f"unknown agent {agent!r} for training; valid: {', '.join(learned_agent_names())} (or a memory "
              "as --memory package.module:Class)")
    try:
        check_obs_mode(env_id, track)
        get_budget(budget or DEFAULT_BUDGET)
        resolve_device(device)
    except ValueError as exc:
        _fail(str(exc))
    return budget or DEFAULT_BUDGET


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
def train_(agent: str = typer.Option("", "--agent", help="a learned agent (see `tfp-bench list`)"),
           memory: str = MemoryOpt,
           env_id: str = EnvOpt, track: str = TrackOpt,
           budget: str | None = BudgetOpt,
           steps: int = typer.Option(0, min=0, help="override the budget's optimiser steps"),
           mode: str = typer.Option(TRAIN.mode, help=" | ".join(MODES)),
           seed: int = typer.Option(TRAIN.seed, help="training seed"),
           device: str = DeviceOpt,
           out: str = typer.Option("", help="checkpoint path (default checkpoints/<env>__<track>__<agent>__<budget>"
                                   "__seed<seed>.pt, where eval and run look for it)")) -> None:
    """Train a memory agent by imitation on the scripted expert's demos (collected if missing)."""
    from tfp_bench.checkpoint import default_path

    agent = _agent_or_memory(agent, memory)
    budget = _check_training_args(agent, env_id, track, budget, device)
    path = Path(out) if out else default_path(agent, env_id, track, budget_label(budget, steps), seed, common.OUT.checkpoints)
    if path.is_dir():
        _fail(f"--out: {path} is a folder; give the checkpoint's file path")
    try:
        check_writable_dir(path.parent, "--out")
    except ValueError as exc:
        _fail(str(exc))
    _train_with_budget(agent, env_id, track, budget, path, steps, mode, seed, device)


@app.command("run")
def run(agent: str = typer.Option("oracle", "--agent", help="agent name or package.module:Class"),
        memory: str = MemoryOpt,
        env_id: str = EnvOpt, track: str = TrackOpt,
        episodes: int = EpisodesOpt,
        schedule: str = SchedOpt, workers: int = typer.Option(RUN_WORKERS, min=1, help="worker processes"),
        budget: str | None = BudgetOpt, train_seed: int = TrainSeedOpt, noise_scale: float | None = NoiseOpt,
        device: str = DeviceOpt,
        perturb: list[str] = PerturbOpt, record_memory: bool = RecordMemoryOpt, video: int = VideoOpt,
        leaderboard_dir: str = typer.Option("", help="leaderboard folder (default ./leaderboards)"),
        replace: bool = typer.Option(False, help="replace this agent's existing leaderboard entry"),
        allow_dirty: bool = typer.Option(False, help="add it even when evaluated from a modified (dirty) tree "
                                         "(the leaderboard flags it)")) -> None:
    """Collect demos and train if needed (learned agents), evaluate, write results, update the leaderboard."""
    from tfp_bench.checkpoint import find_checkpoint
    from tfp_bench.envs import check_obs_mode
    from tfp_bench.leaderboard import SubmissionError, render, submit

    agent = _agent_or_memory(agent, memory, default="oracle")
    executor = _executor(schedule)
    conditions = _perturbations(perturb)
    root = _leaderboard_root(leaderboard_dir, must_exist=False)
    try:
        check_obs_mode(env_id, track)
    except ValueError as exc:
        _fail(str(exc))
    _agent_options(agent, "", budget, train_seed, noise_scale)  # a wrong --agent or --budget fails before training
    if _is_learned(agent):
        budget = _check_training_args(agent, env_id, track, budget, device)
        ck_path = find_checkpoint(agent, env_id, track, budget, train_seed, common.OUT.checkpoints)
        if not ck_path.exists():
            _train_with_budget(agent, env_id, track, budget, ck_path, seed=train_seed, device=device)
            # a run folder left from an earlier checkpoint at this path holds other episodes
            _set_aside(_run_dir(agent, env_id, track, schedule, budget, train_seed))
    added = []
    for p in conditions:
        doc, out = _evaluate(env_id, agent, track, episodes, executor, workers, budget=budget, train_seed=train_seed,
                             noise_scale=noise_scale, perturbation=p, record_memory=record_memory, video=video)
        try:
            added.append(submit(out / "results.json", root, replace=replace, allow_dirty=allow_dirty))
        except SubmissionError as exc:
            console.print(f"[yellow]not added to the leaderboard:[/yellow]\n{escape(str(exc))}")
    if not added:
        return
    md_path, html_path = render(root)
    console.print("leaderboard entries: " + ", ".join(map(str, added)) + f"\nrendered: {md_path}, {html_path}")


@app.command("collect")
def collect_(env_id: str = EnvOpt,
             episodes: int = typer.Option(get_budget(DEFAULT_BUDGET).demos, min=1,
                                          help=f"training-seed episodes (default: the {DEFAULT_BUDGET} budget's)"),
             track: str = TrackOpt,
             schedule: str = typer.Option(EXEC.schedule, "--schedule", help="executor schedule of the demos: "
                                          "full | adaptive | random | jitter | mixed (episode i under the i-th of "
                                          "full, adaptive, random, jitter, in turn)"),
             out: str = typer.Option("", help="dataset folder (default data/<env>__<track>__<schedule>__<N>)"),
             from_hdf5: bool = typer.Option(False, "--from-hdf5", help="convert LIBERO's recorded demonstrations "
                                            "(robomimic-layout HDF5 FILES, TFP/LIBERO-* envs) instead of running "
                                            "the expert"),
             files: list[str] = typer.Argument(None, help="with --from-hdf5: the HDF5 files", show_default=False)
             ) -> None:
    """Collect scripted-expert demonstrations through the executor into a TensorDict memmap,
    or, with --from-hdf5, convert LIBERO's recorded demonstrations."""
    if out:
        try:
            check_writable_dir(out, "--out")
        except ValueError as exc:
            _fail(str(exc))
    if files and not from_hdf5:
        _fail(f"collect takes files only with --from-hdf5, got {files}")
    if from_hdf5:
        if not files:
            _fail("--from-hdf5 needs one or more LIBERO demonstration files: tfp-bench collect --env "
                  "TFP/LIBERO-Object-v0 --from-hdf5 FILE...")
        _convert(env_id, track, files, Path(out) if out else common.OUT.data / f"{env_id.replace('/', '_')}__{track}__hdf5")
        return
    _collect(env_id, episodes, track, schedule, Path(out) if out else _dataset_dir(env_id, track, schedule, episodes))
