"""The steps of a run as library functions: collect the expert's demonstrations, train a
learned agent, evaluate, submit. :func:`run` is all of them as needed, in order (what
``tfp-bench run`` does). The command line and sweeps are thin callers of these; each step
reports through the :class:`Progress` it is given and raises ValueError for what a user
can get wrong."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from tfp_bench.agents.checkpoint import claim_checkpoint, default_path
from tfp_bench.agents.registry import learned_agent_names
from tfp_bench.board.entries import SubmissionError, submit
from tfp_bench.board.leaderboard import render
from tfp_bench.core.budgets import budget_label, get_budget
from tfp_bench.core.schedules import demo_schedules
from tfp_bench.harness.evaluation import evaluate, load_records
from tfp_bench.harness.executor import ExecutorConfig
from tfp_bench.pipeline.outputs import check_writable_dir
from tfp_bench.pipeline.spec import RunSpec
from tfp_bench.training.config import TrainConfig
from tfp_bench.training.dataset import collect
from tfp_bench.training.train import resolve_device, train


class Progress(Protocol):
    """What a step reports to: a bar per task (rich's ``Progress`` has this surface)."""

    def add_task(self, description: str, total: float | None = ..., completed: float = ..., **fields: Any) -> Any: ...

    def update(self, task: Any, **kwargs: Any) -> None: ...


class Quiet:
    """A :class:`Progress` that shows nothing."""

    def add_task(self, description: str, total: float | None = None, completed: float = 0, **fields: Any) -> int:
        return 0

    def update(self, task: Any, **kwargs: Any) -> None:
        pass


@dataclass(frozen=True)
class Evaluation:
    """What :func:`evaluate_run` gives back: the results document and its run folder."""

    doc: dict[str, Any]
    run_dir: Path


def collect_demos(env_id: str, episodes: int, track: str, schedule: str, dest: Path,
                  progress: Progress = Quiet(), replace: bool = False, inject_noise: float = 0.0) -> dict[str, Any]:
    """Scripted-expert demonstrations on training seeds ``0..episodes-1`` into ``dest``
    (``schedule`` may be ``mixed``; an existing dataset there only with ``replace``;
    ``inject_noise``: DART noise on the expert's executed actions); the dataset's meta."""
    schedules = demo_schedules(schedule)
    task = progress.add_task(f"collect {env_id}", total=episodes, status="")
    return collect(env_id, episodes, dest, track, ExecutorConfig(schedule=schedules[0]), schedules=schedules,
                   on_episode=lambda i, r: progress.update(task, advance=1, status=f"expert ok: {r['success']}"),
                   replace=replace, inject_noise=inject_noise)


def check_trainable(spec: RunSpec, device: str = "auto") -> None:
    """ValueError when ``spec`` cannot be trained here (not a learned agent, a wrong device)."""
    if not spec.agent.learned:
        raise ValueError(f"unknown agent {spec.agent.name!r} for training; valid: {', '.join(learned_agent_names())} "
                         "(or a memory as --memory package.module:Class)")
    resolve_device(device)


def train_agent(spec: RunSpec, out: Path | None = None, steps: int = 0, mode: str = TrainConfig.mode,
                device: str = "auto", progress: Progress = Quiet(),
                on_collect: Callable[[dict[str, Any]], None] | None = None, replace: bool = False) -> Path:
    """Train ``spec``'s learned agent on its budget's demonstrations (collected first when
    missing) into ``out`` (default: where evaluation looks, ``spec.checkpoint_path()``);
    ``steps`` overrides the budget's optimiser steps. An existing checkpoint there is
    replaced only with ``replace`` (any other file never), refused before collecting.
    Returns the checkpoint's path."""
    check_trainable(spec, device)
    budget = get_budget(spec.agent.budget)
    if out is None:
        label = budget_label(spec.agent.budget, steps)
        out = spec.checkpoint_path() if label == spec.agent.budget else default_path(
            spec.agent.name, spec.env_id, spec.track, label, spec.agent.train_seed, spec.outputs.checkpoints)
    claim_checkpoint(out, replace)
    data = spec.dataset_dir()
    if not (data / "meta.json").exists():
        meta = collect_demos(spec.env_id, budget.demos, spec.track, spec.demo_schedule(), data, progress,
                             inject_noise=spec.demo_noise())
        if on_collect is not None:
            on_collect(meta)
    n = steps or budget.steps
    cfg = TrainConfig(steps=n, mode=mode, seed=spec.agent.train_seed, log_every=max(1, min(100, n // 20)))
    task = progress.add_task(f"train {spec.agent.name} ({mode})", total=n, status="")
    return train(data, spec.agent.name, out, cfg, device=device, replace=replace, on_log=lambda e: progress.update(
        task, completed=e["step"], status=f"loss {e['loss']:.4f}  {e['chunks_per_s']:.0f} chunks/s"))


def evaluate_run(spec: RunSpec, episodes: int = 100, workers: int = 1, out: Path | None = None,
                 record_memory: bool = False, video: int = 0, progress: Progress = Quiet()) -> Evaluation:
    """Evaluate ``spec`` on the protocol's first ``episodes`` test seeds into ``out``
    (default ``spec.run_dir()``), resuming what a stopped run left there."""
    path = spec.checkpoint_path()
    if spec.agent.learned and not spec.agent.checkpoint and not path.exists():  # the look-up LearnedAgent makes
        seed = "" if spec.agent.train_seed == 0 else f" --seed {spec.agent.train_seed}"
        raise ValueError(f"no checkpoint for agent {spec.agent.name!r} on {spec.env_id} ({spec.track} track, budget "
                         f"{spec.agent.budget!r}) at {path}; train one with `tfp-bench train --agent "
                         f"{spec.agent.name} --env {spec.env_id} --budget {spec.agent.budget}{seed}`")
    cfg = spec.eval_config(episodes, workers, record_memory, video)
    out = Path(out) if out else spec.run_dir()
    check_writable_dir(out, "--out")
    already = len(load_records(out))
    under = f" under {cfg.perturbation}" if cfg.perturbation else ""
    task = progress.add_task(f"eval {spec.agent.name} on {spec.env_id}{under}", total=episodes,
                             completed=min(already, episodes), status=f"resumed {already}" if already else "")
    wins = [0]

    def tick(rec: dict[str, Any]) -> None:
        wins[0] += rec["success"]
        progress.update(task, advance=1, status=f"new successes {wins[0]}")

    return Evaluation(evaluate(cfg, out, on_episode=tick), out)


def set_aside(run_dir: Path) -> Path | None:
    """Rename an existing run folder (episodes of an older checkpoint) to ``<name>.prevN``
    so nothing is lost or mixed; the new name, or None when there was none."""
    if not run_dir.exists():
        return None
    n = 1
    while run_dir.with_name(f"{run_dir.name}.prev{n}").exists():
        n += 1
    dest = run_dir.with_name(f"{run_dir.name}.prev{n}")
    run_dir.rename(dest)
    return dest


@dataclass(frozen=True)
class RunOutcome:
    """What :func:`run` did: the evaluations (one per condition), the entries it added,
    the submissions refused (with why), and the run folder set aside for a new checkpoint."""

    evaluations: tuple[Evaluation, ...]
    added: tuple[Path, ...]
    refused: tuple[tuple[Path, str], ...]
    set_aside: Path | None = None
    trained: Path | None = None


def run(spec: RunSpec, perturbations: list[str | None] | None = None, episodes: int = 100, workers: int = 1,
        leaderboard: Path | None = None, replace: bool = False, allow_dirty: bool = False, device: str = "auto",
        record_memory: bool = False, video: int = 0, progress: Progress = Quiet(),
        on_evaluated: Callable[[Evaluation], None] | None = None,
        on_collect: Callable[[dict[str, Any]], None] | None = None) -> RunOutcome:
    """The whole pipeline of one run spec: collect and train when the learned agent has no
    checkpoint yet, evaluate under each of ``perturbations`` (default: clean only), submit
    each results file to ``leaderboard`` (default the outputs' ``leaderboards/``) and render
    it once at the end."""
    root = leaderboard if leaderboard is not None else spec.outputs.leaderboards
    check_writable_dir(root, "leaderboard folder")
    trained = moved = None
    if spec.agent.learned:
        check_trainable(spec, device)
        if not spec.agent.checkpoint and not spec.checkpoint_path().exists():
            trained = train_agent(spec, device=device, progress=progress, on_collect=on_collect)
            # a run folder left from an earlier checkpoint at this path holds other episodes
            moved = set_aside(spec.under(None).run_dir())
    evaluations, added, refused = [], [], []
    for p in perturbations or [None]:
        ev = evaluate_run(spec.under(p), episodes, workers, record_memory=record_memory, video=video,
                          progress=progress)
        evaluations.append(ev)
        if on_evaluated is not None:
            on_evaluated(ev)
        try:
            added.append(submit(ev.run_dir / "results.json", root, replace=replace, allow_dirty=allow_dirty))
        except SubmissionError as exc:
            refused.append((ev.run_dir / "results.json", str(exc)))
    if added:
        render(root)
    return RunOutcome(tuple(evaluations), tuple(added), tuple(refused), moved, trained)
