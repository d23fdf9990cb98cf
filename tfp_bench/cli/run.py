"""The commands that produce: collect demonstrations, train, evaluate, serve, and ``run``
(all of them as needed, then the leaderboard). Each builds a run spec
(``tfp_bench.pipeline.spec``) and calls the pipeline's steps (``tfp_bench.pipeline.steps``)."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.markup import escape

from tfp_bench.agents.registry import is_learned, learned_agent_names
from tfp_bench.core.budgets import get_budget
from tfp_bench.harness.demo_noise import check_demo_noise
from tfp_bench.harness.eval_config import EvalConfig
from tfp_bench.harness.run_folder import load_records
from tfp_bench.harness.workers import Terminated
from tfp_bench.pipeline import steps
from tfp_bench.pipeline.outputs import check_writable_dir
from tfp_bench.pipeline.spec import RunSpec, agent_or_memory, perturbation_conditions
from tfp_bench.serving.server import check_servable, serve
from tfp_bench.training.config import MODES
from tfp_bench.training.hdf5_demos import convert_hdf5

from . import common
from .common import (EXEC, TRAIN, BudgetOpt, DeviceOpt, EnvOpt, EpisodesOpt, MemoryOpt, NoiseOpt, PerturbOpt,
                     RecordMemoryOpt, SchedOpt, TrackOpt, TrainSeedOpt, VideoOpt, app, console, fail, leaderboard_root,
                     results_table)
from .progress import make_progress

#: `run` is the one-command path: it uses both cores of a laptop-class machine
RUN_WORKERS = 2


def _spec(agent: str, env_id: str = common.DEFAULT_ENV, track: str = "state", schedule: str | None = None,
          **options) -> RunSpec:
    """The run spec of a command's flags (exit 2 with the reason when they do not fit)."""
    try:
        return RunSpec.resolve(agent, env_id, track, schedule, outputs=common.OUT, **options)
    except ValueError as exc:
        fail(str(exc))


def _conditions(perturb: list[str]) -> list[str | None]:
    try:
        return perturbation_conditions(perturb)
    except ValueError as exc:
        fail(str(exc))


def _agent(agent: str, memory: str, default: str = "") -> str:
    try:
        return agent_or_memory(agent, memory, default)
    except ValueError as exc:
        fail(str(exc))


def _evaluate(spec: RunSpec, episodes: int, workers: int, out: str = "", record_memory: bool = False,
              video: int = 0) -> steps.Evaluation:
    """Evaluate with a progress display; a stop (Ctrl-C, SIGTERM) keeps the finished episodes."""
    run_dir = Path(out) if out else spec.run_dir()
    try:
        with make_progress(console) as prog:
            ev = steps.evaluate_run(spec, episodes, workers, run_dir, record_memory, video, prog)
    except ValueError as exc:
        fail(str(exc))
    except KeyboardInterrupt as exc:  # Ctrl-C, or SIGTERM (``workers.Terminated``)

        console.print(f"stopped: {len(load_records(run_dir))} episode(s) kept in {run_dir}; run the same command to "
                      "resume")
        raise typer.Exit(143 if isinstance(exc, Terminated) else 130)
    _print_evaluation(ev)
    return ev


@app.command("eval")
def eval_(agent: str = typer.Option("", "--agent", help="agent name or package.module:Class"),
          memory: str = MemoryOpt,
          env_id: str = EnvOpt, track: str = TrackOpt,
          episodes: int = EpisodesOpt,
          schedule: str = SchedOpt, horizon: int = typer.Option(EXEC.horizon, min=1, help="chunk horizon H"),
          e_min: int = typer.Option(EXEC.e_min, min=1, help="fewest executed actions per query"),
          workers: int = typer.Option(EvalConfig.workers, min=1, help="worker processes"),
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
    name = _agent(agent, memory)
    conditions = _conditions(perturb)
    if out and len(conditions) > 1:
        fail("--out names one run folder; give one --perturb with it, or leave --out out for a sweep")
    spec = _spec(name, env_id, track, schedule, horizon=horizon, e_min=e_min, checkpoint=checkpoint, budget=budget,
                 train_seed=train_seed, noise_scale=noise_scale, remote=remote, remote_timeout=remote_timeout)
    for p in conditions:
        _evaluate(spec.under(p), episodes, workers, out, record_memory, video)


@app.command("serve")
def serve_(agent: str = typer.Option("", "--agent", help="the agent to serve (see `tfp-bench list`)"),
           memory: str = MemoryOpt,
           checkpoint: str = typer.Option("", help="weights of a learned agent (default: the checkpoint that "
                                          "`tfp-bench train` wrote for --budget and --train-seed, found by the "
                                          "client's env and track)"),
           budget: str | None = BudgetOpt, train_seed: int = TrainSeedOpt, noise_scale: float | None = NoiseOpt,
           host: str = typer.Option("127.0.0.1", help="address to listen on"),
           port: int = typer.Option(8000, min=0, max=65535, help="port (0: any free one, printed)"),
           token: str = typer.Option("", envvar="TFP_SERVE_TOKEN", show_default=False,
                                     help="shared token (>= 16 characters) every client must send; clients read "
                                          "it from TFP_SERVE_TOKEN [env: TFP_SERVE_TOKEN]")) -> None:
    """Serve an agent over a websocket (openpi-style msgpack), for `eval --agent remote
    --remote ws://HOST:PORT` on other machines; one agent per connection."""
    name = _agent(agent, memory)
    try:
        check_servable(name)
    except ValueError as exc:
        fail(str(exc))
    spec = _spec(name, checkpoint=checkpoint, budget=budget, train_seed=train_seed, noise_scale=noise_scale)
    try:
        serve(name, spec.agent.lookup_options(spec.outputs.checkpoints), host, port,
              ready=lambda url: print(f"serving {name} on {url}", flush=True), token=token or None)
    except ValueError as exc:
        fail(str(exc))
    except OSError as exc:
        fail(f"cannot listen on {host}:{port}: {exc}")


def _collect(env_id: str, episodes: int, track: str, schedule: str, dest: Path, replace: bool = False,
             inject_noise: float = 0.0) -> dict:
    try:
        with make_progress(console) as prog:
            meta = steps.collect_demos(env_id, episodes, track, schedule, dest, prog, replace=replace,
                                       inject_noise=inject_noise)
    except ValueError as exc:
        fail(str(exc))
    _print_collected(meta, dest)
    return meta


def _print_collected(meta: dict, dest: Path) -> None:
    console.print(f"{meta['episodes']} episodes, {meta['queries']} queries, expert success "
                  f"{meta['expert_success']}/{meta['episodes']} -> {dest} (sha256 {meta['sha256'][:12]})")


def _convert(env_id: str, track: str, files: list[str], dest: Path, replace: bool = False) -> dict:
    try:
        meta = convert_hdf5(files, env_id, dest, track, replace=replace)
    except ValueError as exc:
        fail(str(exc))
    bad = [f"{d['file']}:{d['demo']}" for d in meta["source"]["demos"]
           if d["recorded_success"] is not None and d["recorded_success"] != d["replay_success"]]
    console.print(f"{meta['episodes']} demonstrations, {meta['queries']} queries, replayed successfully "
                  f"{meta['expert_success']}/{meta['episodes']} -> {dest} (sha256 {meta['sha256'][:12]})")
    if bad:
        console.print(f"[yellow]replay disagrees with the recording for {len(bad)}: {', '.join(bad[:10])}[/yellow]")
    return meta


def _train(spec: RunSpec, out: Path | None = None, steps_: int = 0, mode: str = TRAIN.mode,
           device: str = "auto", replace: bool = False) -> Path:
    try:
        with make_progress(console) as prog:
            path = steps.train_agent(spec, out, steps_, mode, device, prog,
                                     on_collect=lambda meta: _print_collected(meta, spec.dataset_dir()),
                                     replace=replace)
    except ValueError as exc:
        fail(str(exc))
    console.print(f"checkpoint: {path}")
    return path


def _trainable(spec: RunSpec, device: str) -> RunSpec:
    try:
        steps.check_trainable(spec, device)
    except ValueError as exc:
        fail(str(exc))
    return spec


@app.command("train")
def train_(agent: str = typer.Option("", "--agent", help="a learned agent (see `tfp-bench list`)"),
           memory: str = MemoryOpt,
           env_id: str = EnvOpt, track: str = TrackOpt,
           budget: str | None = BudgetOpt,
           steps_: int = typer.Option(0, "--steps", min=0, help="override the budget's optimiser steps"),
           mode: str = typer.Option(TRAIN.mode, help=" | ".join(MODES)),
           seed: int = typer.Option(TRAIN.seed, help="training seed"),
           device: str = DeviceOpt,
           out: str = typer.Option("", help="checkpoint path (default checkpoints/<env>__<track>__<agent>__<budget>"
                                   "__seed<seed>.pt, where eval and run look for it)"),
           replace: bool = typer.Option(False, "--replace", help="overwrite the checkpoint at the path (never a "
                                        "file that is not a tfp-bench checkpoint)")) -> None:
    """Train a memory agent by imitation on the scripted expert's demos (collected if missing)."""
    name = _agent(agent, memory)
    if not is_learned(name):
        fail(f"unknown agent {name!r} for training; valid: {', '.join(learned_agent_names())} (or a memory as "
             "--memory package.module:Class)")
    spec = _spec(name, env_id, track, budget=budget, train_seed=seed)
    _trainable(spec, device)
    path = Path(out) if out else None
    if path is not None:
        if path.is_dir():
            fail(f"--out: {path} is a folder; give the checkpoint's file path")
        try:
            check_writable_dir(path.parent, "--out")
        except ValueError as exc:
            fail(str(exc))
    _train(spec, path, steps_, mode, device, replace)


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
    name = _agent(agent, memory, default="oracle")
    conditions = _conditions(perturb)
    root = leaderboard_root(leaderboard_dir, must_exist=False)
    spec = _spec(name, env_id, track, schedule, budget=budget, train_seed=train_seed, noise_scale=noise_scale)
    if spec.agent.learned:
        _trainable(spec, device)
    try:
        with make_progress(console) as prog:
            outcome = steps.run(spec, conditions, episodes, workers, root, replace, allow_dirty, device,
                                record_memory, video, prog, on_evaluated=_print_evaluation,
                                on_collect=lambda meta: _print_collected(meta, spec.dataset_dir()))
    except ValueError as exc:
        fail(str(exc))
    except KeyboardInterrupt as exc:  # Ctrl-C, or SIGTERM (``workers.Terminated``)
        console.print("stopped: the finished episodes are kept in the run folder; run the same command to resume")
        raise typer.Exit(143 if isinstance(exc, Terminated) else 130)
    if outcome.set_aside is not None:
        console.print(f"earlier episodes of this agent (another checkpoint) moved to {outcome.set_aside}")
    for _, why in outcome.refused:
        console.print(f"[yellow]not added to the leaderboard:[/yellow]\n{escape(why)}")
    if outcome.added:
        console.print("leaderboard entries: " + ", ".join(map(str, outcome.added))
                      + f"\nrendered: {root / 'LEADERBOARD.md'}, {root / 'index.html'}")


def _print_evaluation(ev: steps.Evaluation) -> None:
    console.print(results_table(ev.doc))
    console.print(f"results: {ev.run_dir / 'results.json'}")


@app.command("collect")
def collect_(env_id: str = EnvOpt,
             episodes: int = typer.Option(get_budget(common.DEFAULT_BUDGET).demos, min=1,
                                          help=f"training-seed episodes (default: the {common.DEFAULT_BUDGET} "
                                               "budget's)"),
             track: str = TrackOpt,
             schedule: str = typer.Option(EXEC.schedule, "--schedule", help="executor schedule of the demos: "
                                          "full | adaptive | random | jitter | mixed (episode i under the i-th of "
                                          "full, adaptive, random, jitter, in turn)"),
             out: str = typer.Option("", help="dataset folder (default data/<env>__<track>__<schedule>__<N>)"),
             from_hdf5: bool = typer.Option(False, "--from-hdf5", help="convert LIBERO's recorded demonstrations "
                                            "(robomimic-layout HDF5 FILES, TFP/LIBERO-* envs) instead of running "
                                            "the expert"),
             files: list[str] = typer.Argument(None, help="with --from-hdf5: the HDF5 files", show_default=False),
             replace: bool = typer.Option(False, "--replace", help="overwrite the dataset at the path (never a folder "
                                          "that is not a tfp-bench dataset)"),
             inject_noise: float = typer.Option(0.0, "--inject-noise", metavar="SIGMA",
                                                help="DART: Gaussian noise on the expert's executed arm actions, SIGMA "
                                                     "times each dimension's half-range (0 to 1; the recorded chunks "
                                                     "stay the expert's clean ones)")) -> None:
    """Collect scripted-expert demonstrations through the executor into a TensorDict memmap,
    or, with --from-hdf5, convert LIBERO's recorded demonstrations."""
    if out:
        try:
            check_writable_dir(out, "--out")
        except ValueError as exc:
            fail(str(exc))
    if files and not from_hdf5:
        fail(f"collect takes files only with --from-hdf5, got {files}")
    try:
        inject_noise = check_demo_noise(inject_noise)
    except ValueError as exc:
        fail(f"--inject-noise: {exc}")
    if inject_noise and from_hdf5:
        fail("--inject-noise runs the expert; it does not apply to recorded demonstrations (--from-hdf5)")
    if from_hdf5:
        if not files:
            fail("--from-hdf5 needs one or more LIBERO demonstration files: tfp-bench collect --env "
                 "TFP/LIBERO-Object-v0 --from-hdf5 FILE...")
        _convert(env_id, track, files, Path(out) if out else common.OUT.data / f"{env_id.replace('/', '_')}__{track}__hdf5",
                 replace)
        return
    _collect(env_id, episodes, track, schedule,
             Path(out) if out else common.OUT.dataset_dir(env_id, track, schedule, episodes, inject_noise), replace,
             inject_noise)
