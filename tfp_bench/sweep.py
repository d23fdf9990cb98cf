"""Sweeps: agents x envs x training seeds x schedules x perturbations from one spec file,
each job collect (cached, shared) -> train -> evaluate -> submit, run side by side on
local processes or on Ray, resumable, with one merged comparison table at the end
(``tfp-bench sweep SPEC``; spec files in ``sweeps/``).

A spec is TOML (or JSON) with these keys (``SweepSpec``)::

    agents = ["tfp", "reactive"]          # required
    envs = ["TFP/ShellGameTouch-v0"]      # required
    schedules = ["adaptive"]              # executor schedules of the evaluations
    train_seeds = [0]
    perturbations = []                    # "dim:level" conditions, each besides clean
    budget = "quick"                      # training budget of the learned agents
    track = "state"
    episodes = 100
    noise_scale = 0.0                     # optional: the learned agents' --noise-scale
    workers = 1                           # evaluation workers inside a job

A job is one agent on one env with one training seed: ``tfp-bench run`` per schedule
(all the spec's perturbations in the same call). The demonstrations every learned job of an
env needs are collected first, one env per job, so no two jobs write the same dataset.
A job whose every results file exists is skipped; a started one resumes (``run`` keeps
trained checkpoints and finished episodes). Jobs run as subprocesses, so a job that
fails is reported with its log and the others go on.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
import tomllib
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

BACKENDS = ("local", "ray")


@dataclass(frozen=True)
class SweepSpec:
    """A sweep (see the module doc); ``__post_init__`` checks every value."""

    agents: tuple[str, ...]
    envs: tuple[str, ...]
    schedules: tuple[str, ...] = ("adaptive",)
    train_seeds: tuple[int, ...] = (0,)
    perturbations: tuple[str, ...] = ()
    budget: str = "standard"
    track: str = "state"
    episodes: int = 100
    noise_scale: float | None = None
    workers: int = 1

    def __post_init__(self) -> None:
        from tfp_bench.agent import resolve_agent
        from tfp_bench.budgets import get_budget
        from tfp_bench.envs import check_obs_mode
        from tfp_bench.envs.perturbation import parse_perturbation
        from tfp_bench.executor import SCHEDULES

        for name in ("agents", "envs", "schedules", "train_seeds"):
            if not getattr(self, name):
                raise ValueError(f"sweep spec: {name} is empty")
        for agent in self.agents:
            resolve_agent(agent)  # an unknown name fails listing the valid ones
        for env in self.envs:
            check_obs_mode(env, self.track)
        for s in self.schedules:
            if s not in SCHEDULES:
                raise ValueError(f"sweep spec: unknown schedule {s!r}; valid: {', '.join(SCHEDULES)}")
        for p in self.perturbations:
            parse_perturbation(p)
        get_budget(self.budget)
        if self.episodes < 1 or self.workers < 1:
            raise ValueError(f"sweep spec: episodes and workers must be >= 1, got {self.episodes} and {self.workers}")

    def is_learned(self, agent: str) -> bool:
        from tfp_bench.agent import is_learned

        return is_learned(agent)


_TYPES: dict[str, tuple[type, ...]] = {"agents": (str,), "envs": (str,), "schedules": (str,), "train_seeds": (int,),
                                       "perturbations": (str,), "budget": (str,), "track": (str,),
                                       "episodes": (int,), "noise_scale": (int, float), "workers": (int,)}


def parse_spec(doc: Any, source: str = "spec") -> SweepSpec:
    """A :class:`SweepSpec` from a parsed TOML/JSON document; ValueError saying what is wrong."""
    if not isinstance(doc, dict):
        raise ValueError(f"{source}: a sweep spec is a table of keys, got {type(doc).__name__}")
    known = {f.name for f in fields(SweepSpec)}
    unknown = sorted(set(doc) - known)
    if unknown:
        raise ValueError(f"{source}: unknown keys {unknown}; valid: {', '.join(sorted(known))}")
    for key in ("agents", "envs"):
        if key not in doc:
            raise ValueError(f"{source}: missing {key!r} (a list)")
    kwargs: dict[str, Any] = {}
    for key, value in doc.items():
        want = _TYPES[key]
        if key in ("agents", "envs", "schedules", "train_seeds", "perturbations"):
            if not isinstance(value, list) or not all(isinstance(v, want) and not isinstance(v, bool) for v in value):
                raise ValueError(f"{source}: {key} must be a list of {want[0].__name__}, got {value!r}")
            value = tuple(value)
        elif not isinstance(value, want) or isinstance(value, bool):
            raise ValueError(f"{source}: {key} must be {' or '.join(t.__name__ for t in want)}, got {value!r}")
        kwargs[key] = value
    try:
        return SweepSpec(**kwargs)
    except ValueError as exc:
        raise ValueError(f"{source}: {exc}") from exc


def load_spec(path: str | Path) -> SweepSpec:
    """The spec in a ``.toml`` or ``.json`` file."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"sweep spec {path} does not exist")
    try:
        text = path.read_text(encoding="utf-8")
        doc = json.loads(text) if path.suffix == ".json" else tomllib.loads(text)
    except (UnicodeDecodeError, json.JSONDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ValueError(f"sweep spec {path}: cannot be parsed ({exc})") from exc
    return parse_spec(doc, str(path))


@dataclass(frozen=True)
class Job:
    """One agent on one env with one training seed: its ``tfp-bench`` argv lists and the
    results files they write."""

    name: str
    commands: tuple[tuple[str, ...], ...]
    results: tuple[Path, ...] = field(default=())

    def done(self) -> bool:
        return all(p.is_file() for p in self.results)


def _results(spec: SweepSpec, outputs: str, agent: str, env: str, schedule: str, seed: int,
             perturbation: str | None) -> Path:
    from tfp_bench.cli.common import _run_dir
    from tfp_bench.outputs import Outputs

    return _run_dir(agent, env, spec.track, schedule, spec.budget, seed, spec.noise_scale, perturbation,
                    Outputs(Path(outputs))) / "results.json"


def plan(spec: SweepSpec, allow_dirty: bool = False, outputs: str = ".") -> tuple[list[Job], list[Job]]:
    """(collection jobs, one per env with a learned agent; the sweep's jobs), their
    outputs under ``outputs``."""
    from tfp_bench.budgets import get_budget
    from tfp_bench.envs import task_spec

    demos = str(get_budget(spec.budget).demos)
    collect = [Job(f"collect {env}", (("collect", "--env", env, "--track", spec.track, "--episodes", demos,
                                       "--schedule", task_spec(env).demo_schedule),))
               for env in spec.envs] if any(spec.is_learned(a) for a in spec.agents) else []
    jobs = []
    for env in spec.envs:
        for agent in spec.agents:
            seeds = spec.train_seeds if spec.is_learned(agent) else (spec.train_seeds[0],)
            for seed in seeds:
                cmds, results = [], []
                for schedule in spec.schedules:
                    cmd = ["run", "--agent", agent, "--env", env, "--track", spec.track, "--schedule", schedule,
                           "--episodes", str(spec.episodes), "--workers", str(spec.workers)]
                    if spec.is_learned(agent):
                        cmd += ["--budget", spec.budget, "--train-seed", str(seed)]
                        if spec.noise_scale is not None:
                            cmd += ["--noise-scale", f"{spec.noise_scale:g}"]
                    if allow_dirty:
                        cmd.append("--allow-dirty")
                    cmds.append(tuple(cmd))
                    results.append(_results(spec, outputs, agent, env, schedule, seed, None))
                    if spec.perturbations:
                        cmds.append(tuple(cmd + ["--perturb", ",".join(spec.perturbations)]))
                        results += [_results(spec, outputs, agent, env, schedule, seed, p) for p in spec.perturbations]
                label = f"{agent} on {env}" + (f", training seed {seed}" if spec.is_learned(agent) else "")
                jobs.append(Job(label, tuple(cmds), tuple(results)))
    return collect, jobs


def collect_needed(job: Job, spec: SweepSpec, outputs: str = ".") -> bool:
    """Whether a collection job's demonstrations are still missing under ``outputs``."""
    from tfp_bench.budgets import get_budget
    from tfp_bench.envs import task_spec
    from tfp_bench.outputs import Outputs

    env = job.commands[0][2]
    data = Outputs(Path(outputs)).dataset_dir(env, spec.track, task_spec(env).demo_schedule,
                                              get_budget(spec.budget).demos)
    return not (data / "meta.json").exists()


def execute(job: Job, outputs: str, log_dir: str) -> tuple[str, int, float]:
    """Run a job's commands one after another (stopping at the first that fails), its output
    in ``<log_dir>/<job>.log``; (name, exit code, seconds)."""
    t0 = time.perf_counter()
    log = Path(log_dir) / (job.name.replace("/", "_").replace(" ", "_").replace(",", "") + ".log")
    log.parent.mkdir(parents=True, exist_ok=True)
    rc = 0
    with open(log, "a", encoding="utf-8") as f:
        for cmd in job.commands:
            argv = [sys.executable, "-c", "from tfp_bench.cli import app; app()", "--outputs", outputs, *cmd]
            f.write(f"$ tfp-bench {' '.join(cmd)}\n")
            f.flush()
            rc = subprocess.run(argv, stdout=f, stderr=subprocess.STDOUT, env={**_env(), "COLUMNS": "200"}).returncode
            if rc != 0:
                break
    return job.name, rc, time.perf_counter() - t0


def _env() -> dict[str, str]:
    import os

    return {**os.environ, "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", "1")}


def _local(jobs: list[Job], n: int, outputs: str, log_dir: str, report: Callable[[str, int, float], None]) -> None:
    with ThreadPoolExecutor(max_workers=n) as pool:  # each job is a subprocess: threads only wait
        for fut in as_completed([pool.submit(execute, j, outputs, log_dir) for j in jobs]):
            report(*fut.result())


def _ray(jobs: list[Job], n: int, outputs: str, log_dir: str, report: Callable[[str, int, float], None],
         address: str | None) -> None:
    try:
        import ray
    except ImportError as exc:
        raise ValueError("--backend ray needs Ray: pip install -e '.[ray]' (the README's set-up installs it)") from exc
    started = not ray.is_initialized()
    if started:
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=n, include_dashboard=False, log_to_driver=False)
    try:
        task = ray.remote(num_cpus=1)(execute)
        pending = {task.remote(j, outputs, log_dir): j for j in jobs}
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                pending.pop(ref)
                report(*ray.get(ref))
    finally:
        if started:
            ray.shutdown()


def run_sweep(spec: SweepSpec, backend: str = "local", jobs: int = 2, address: str | None = None,
              outputs: str = ".", allow_dirty: bool = False,
              report: Callable[[str], None] = print) -> tuple[list[Path], list[str]]:
    """Run a sweep: the collections, then every job not yet done, on ``backend`` with
    ``jobs`` side by side. Returns (the results files that exist, the failed jobs' names)."""
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; valid: {', '.join(BACKENDS)}")
    if jobs < 1:
        raise ValueError(f"jobs must be >= 1, got {jobs}")
    collect, work = plan(spec, allow_dirty, outputs)
    todo = [j for j in work if not j.done()]
    collect = [j for j in collect if collect_needed(j, spec, outputs)] if todo else []
    report(f"sweep: {len(work)} jobs, {len(work) - len(todo)} already done, {len(todo)} to run"
           + (f"; {len(collect)} demonstration set(s) to collect first" if collect else ""))
    failed: list[str] = []
    count = [0]
    log_dir = str(Path(outputs) / "runs" / "sweep-logs")

    def done(name: str, rc: int, seconds: float, total: int) -> None:
        count[0] += 1
        report(f"[{count[0]}/{total}] {name}: {'ok' if rc == 0 else f'FAILED (exit {rc})'} in {seconds:.0f} s")
        if rc != 0:
            failed.append(name)

    for stage in (collect, todo):
        if not stage:
            continue
        count[0] = 0
        total = len(stage)
        cb = lambda name, rc, s, total=total: done(name, rc, s, total)  # noqa: E731
        if backend == "local":
            _local(stage, jobs, outputs, log_dir, cb)
        else:
            _ray(stage, jobs, outputs, log_dir, cb, address)
        if failed and stage is collect:
            break  # training jobs need their demonstrations
    results = [p for j in work for p in j.results if p.is_file()]
    return results, failed


def merged_tables(results: list[Path], baseline: str) -> str:
    """One comparison table per env and track over the clean results files
    (``tfp_bench.compare``), the baseline ``baseline`` where the sweep has it."""
    from tfp_bench.compare import comparison_table, load_results

    docs = [d for d in load_results(results) if not d.get("perturbation")]
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for d in docs:
        groups.setdefault((d["env"]["id"], d["track"]), []).append(d)
    out = []
    for (env, track), ds in sorted(groups.items()):
        base = baseline if any(d["agent"]["name"] == baseline for d in ds) else ds[0]["agent"]["name"]
        out += [f"## {env} ({track} track), against {base}", "", comparison_table(ds, base), ""]
    return "\n".join(out)
