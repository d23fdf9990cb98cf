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

A job is one agent on one env with one training seed: the pipeline's ``run``
(``tfp_bench.pipeline.steps.run``) per schedule, all the spec's perturbations in the same
call, on the run specs the sweep resolved once. The demonstrations every learned job of an
env needs are collected first, one env per job, so no two jobs write the same dataset. A
job whose every results file exists is skipped; a started one resumes (``run`` keeps
trained checkpoints and finished episodes). Each job runs in a process of its own (a
spawned worker, or a Ray task), its output in a log, so a job that fails is reported with
its log and the others go on.
"""

from __future__ import annotations

import contextlib
import json
import math
import multiprocessing as mp
import os
import signal
import sys
import threading
import time
import tomllib
import traceback
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor, as_completed
from contextlib import contextmanager
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from tfp_bench.agents.registry import is_learned, names_outside_code, resolve_agent
from tfp_bench.board.compare import comparison_table, load_results
from tfp_bench.core.budgets import canonical_budget, get_budget
from tfp_bench.core.schedules import SCHEDULES
from tfp_bench.core.seeds import MAX_TEST_EPISODES
from tfp_bench.envs import check_obs_mode, task_spec
from tfp_bench.envs.perturbation import parse_perturbation
from tfp_bench.pipeline import steps
from tfp_bench.pipeline.outputs import Outputs
from tfp_bench.pipeline.spec import RunSpec

BACKENDS = ("local", "ray")
#: bounds of a spec: entries per list, jobs, a job's evaluation workers, a training seed
MAX_LIST = 1000
MAX_JOBS = 10_000
MAX_WORKERS = 64
MAX_TRAIN_SEED = 2**31 - 1
MAX_SPEC_BYTES = 1 << 20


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
        for name in ("agents", "envs", "schedules", "train_seeds", "perturbations"):
            values = getattr(self, name)
            if len(values) > MAX_LIST:
                raise ValueError(f"sweep spec: {name} has {len(values)} entries, at most {MAX_LIST}")
            twice = sorted({str(v) for v in values if values.count(v) > 1})
            if twice:
                raise ValueError(f"sweep spec: {name} lists {twice} more than once (their runs would share one folder)")
        for env in self.envs:
            cls = task_spec(env).env_class()
            for p in self.perturbations:
                cls.check_perturbation(parse_perturbation(p))   # a dimension the env refuses fails here
        for seed in self.train_seeds:
            if not 0 <= seed <= MAX_TRAIN_SEED:
                raise ValueError(f"sweep spec: train_seeds must be in [0, {MAX_TRAIN_SEED}], got {seed}")
        object.__setattr__(self, "budget", canonical_budget(self.budget))
        if not 1 <= self.episodes <= MAX_TEST_EPISODES:
            raise ValueError(f"sweep spec: episodes must be in [1, {MAX_TEST_EPISODES}], got {self.episodes}")
        if not 1 <= self.workers <= MAX_WORKERS:
            raise ValueError(f"sweep spec: workers must be in [1, {MAX_WORKERS}], got {self.workers}")
        if self.noise_scale is not None and not (math.isfinite(self.noise_scale) and self.noise_scale >= 0):
            raise ValueError(f"sweep spec: noise_scale must be a finite number >= 0, got {self.noise_scale}")
        n_jobs = len(self.envs) * len(self.agents) * len(self.train_seeds)
        if n_jobs > MAX_JOBS:
            raise ValueError(f"sweep spec: {n_jobs} jobs (envs x agents x train_seeds), at most {MAX_JOBS}")

    def is_learned(self, agent: str) -> bool:
        return is_learned(agent)


_TYPES: dict[str, tuple[type, ...]] = {"agents": (str,), "envs": (str,), "schedules": (str,), "train_seeds": (int,),
                                       "perturbations": (str,), "budget": (str,), "track": (str,),
                                       "episodes": (int,), "noise_scale": (int, float), "workers": (int,)}


def parse_spec(doc: Any, source: str = "spec", trust_code: bool = False) -> SweepSpec:
    """A :class:`SweepSpec` from a parsed TOML/JSON document; ValueError saying what is wrong.
    An agent named by a module outside tfp-bench is imported only with ``trust_code``."""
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
    outside = [a for a in kwargs["agents"] if names_outside_code(a)]
    if outside and not trust_code:
        raise ValueError(f"{source}: agents {outside} are modules from outside tfp-bench, which the sweep would "
                         "import and run; pass --trust-code to allow it (only for code you trust)")
    try:
        return SweepSpec(**kwargs)
    except ValueError as exc:
        raise ValueError(f"{source}: {exc}") from exc


def load_spec(path: str | Path, trust_code: bool = False) -> SweepSpec:
    """The spec in a ``.toml`` or ``.json`` file (``trust_code``: see :func:`parse_spec`)."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"sweep spec {path} does not exist")
    if path.stat().st_size > MAX_SPEC_BYTES:
        raise ValueError(f"sweep spec {path}: {path.stat().st_size} bytes, more than a spec's {MAX_SPEC_BYTES}")
    try:
        text = path.read_text(encoding="utf-8")
        doc = json.loads(text) if path.suffix == ".json" else tomllib.loads(text)
    except RecursionError as exc:
        raise ValueError(f"sweep spec {path}: nested too deeply to be a sweep spec (a flat table of keys)") from exc
    except (UnicodeDecodeError, json.JSONDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ValueError(f"sweep spec {path}: cannot be parsed ({exc})") from exc
    return parse_spec(doc, str(path), trust_code)


@dataclass(frozen=True)
class Job:
    """One unit of a sweep, run in a process of its own: a collection of demonstrations
    (``collect``: env, episodes, track, schedule, folder), or one agent on one env with one
    training seed (``runs``: its run spec per schedule, each evaluated clean and under
    ``perturbations``), with the results files it writes."""

    name: str
    runs: tuple[RunSpec, ...] = ()
    perturbations: tuple[str, ...] = ()
    episodes: int = 100
    workers: int = 1
    allow_dirty: bool = False
    collect: tuple[str, int, str, str, Path] | None = None
    results: tuple[Path, ...] = ()

    def done(self) -> bool:
        """Whether its every output exists (a collection: its dataset's meta.json)."""
        if self.collect is not None:
            return (self.collect[4] / "meta.json").exists()
        return all(p.is_file() for p in self.results)

    @property
    def commands(self) -> tuple[tuple[str, ...], ...]:
        """The ``tfp-bench`` commands that do what the job does (shown by ``--dry-run`` and in its log)."""
        if self.collect is not None:
            env, n, track, schedule, _ = self.collect
            return (("collect", "--env", env, "--track", track, "--episodes", str(n), "--schedule", schedule),)
        out = []
        for spec in self.runs:
            cmd = ["run", *spec.argv(), "--episodes", str(self.episodes), "--workers", str(self.workers)]
            if self.allow_dirty:
                cmd.append("--allow-dirty")
            out.append(tuple(cmd))
            if self.perturbations:
                out.append(tuple(cmd + ["--perturb", ",".join(self.perturbations)]))
        return tuple(out)


def plan(spec: SweepSpec, allow_dirty: bool = False, outputs: str = ".") -> tuple[list[Job], list[Job]]:
    """(collection jobs, one per env with a learned agent; the sweep's jobs), their
    outputs under ``outputs``."""
    base = Outputs(Path(outputs))
    demos = get_budget(spec.budget).demos
    learned = [a for a in spec.agents if spec.is_learned(a)]
    collect = []
    for env in spec.envs if learned else ():
        first = RunSpec.resolve(learned[0], env, spec.track, outputs=base, budget=spec.budget)
        collect.append(Job(f"collect {env}", collect=(env, demos, spec.track, first.demo_schedule(),
                                                      first.dataset_dir())))
    jobs = []
    for env in spec.envs:
        for agent in spec.agents:
            seeds = spec.train_seeds if spec.is_learned(agent) else (spec.train_seeds[0],)
            for seed in seeds:
                options = ({"budget": spec.budget, "train_seed": seed, "noise_scale": spec.noise_scale}
                           if spec.is_learned(agent) else {})
                runs = tuple(RunSpec.resolve(agent, env, spec.track, schedule, outputs=base, **options)
                             for schedule in spec.schedules)
                results = tuple(r.under(p).run_dir() / "results.json" for r in runs for p in (None, *spec.perturbations))
                label = f"{agent} on {env}" + (f", training seed {seed}" if spec.is_learned(agent) else "")
                jobs.append(Job(label, runs, spec.perturbations, spec.episodes, spec.workers, allow_dirty,
                                results=results))
    return collect, jobs


def collect_needed(job: Job, spec: SweepSpec | None = None, outputs: str = ".") -> bool:
    """Whether a collection job's demonstrations are still missing."""
    return not job.done()


def _log_path(job: Job, log_dir: str) -> Path:
    return Path(log_dir) / (job.name.replace("/", "_").replace(" ", "_").replace(",", "") + ".log")


@contextmanager
def _output_to(log: Path) -> Iterator[None]:
    """This process's stdout and stderr (file descriptors 1 and 2: its workers' too) appended to ``log``."""
    log.parent.mkdir(parents=True, exist_ok=True)
    sys.stdout.flush()
    sys.stderr.flush()
    saved = os.dup(1), os.dup(2)
    fd = os.open(log, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
    try:
        os.dup2(fd, 1)
        os.dup2(fd, 2)
        yield
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for f in (fd, *saved):
            os.close(f)


class _Lines(steps.Quiet):
    """Progress as a line at each tenth of a task, for a job's log."""

    def __init__(self) -> None:
        self.tasks: dict[int, list] = {}

    def add_task(self, description: str, total: float | None = None, completed: float = 0, **fields: Any) -> int:
        self.tasks[len(self.tasks)] = [description, total or 0, completed, -1]
        print(f"{description}: started", flush=True)
        return len(self.tasks) - 1

    def update(self, task: Any, **kwargs: Any) -> None:
        t = self.tasks[task]
        t[2] = kwargs.get("completed", t[2] + kwargs.get("advance", 0))
        tenth = int(10 * t[2] / t[1]) if t[1] else 0
        if tenth > t[3]:
            t[3] = tenth
            print(f"{t[0]}: {t[2]:g}/{t[1]:g} {kwargs.get('status', '')}", flush=True)


def run_job(job: Job) -> None:
    """Do a job here, in this process (one torch thread, as every job of a sweep)."""
    import torch

    torch.set_num_threads(1)
    progress = _Lines()
    if job.collect is not None:
        env, n, track, schedule, dest = job.collect
        meta = steps.collect_demos(env, n, track, schedule, dest, progress)
        print(f"{meta['episodes']} episodes, expert success {meta['expert_success']}/{meta['episodes']} -> {dest}")
        return
    for spec in job.runs:
        print(f"$ tfp-bench run {' '.join(spec.argv())}" + (f" --perturb {','.join(job.perturbations)}"
                                                           if job.perturbations else ""), flush=True)
        outcome = steps.run(spec, [None, *job.perturbations], job.episodes, job.workers,
                            allow_dirty=job.allow_dirty, progress=progress)
        for ev in outcome.evaluations:
            s = ev.doc["summary"]
            print(f"results: {ev.run_dir / 'results.json'} ({s['successes']}/{s['episodes']})", flush=True)
        for path, why in outcome.refused:
            print(f"not added to the leaderboard: {why}", flush=True)


def _job_main(job: Job, log: str) -> None:
    """A job's process: its own process group (so a stopped sweep ends it and its
    evaluation workers together), its output to its log, exit status 1 when it fails."""
    os.setpgrp()
    with _output_to(Path(log)):
        try:
            run_job(job)
        except BaseException as exc:  # noqa: BLE001  (any failure of the job: in its log, as its exit status)
            print(f"FAILED: {exc}\n{traceback.format_exc()}", flush=True)
            sys.stdout.flush()
            os._exit(1)


class SweepStopped(Exception):
    """A sweep stopped by Ctrl-C or SIGTERM: what finished, what was running (ended; a
    rerun resumes it) and what never started."""

    def __init__(self, finished: list[str], running: list[str], queued: list[str]) -> None:
        self.finished, self.running, self.queued = finished, running, queued
        super().__init__(f"sweep stopped: {len(finished)} job(s) finished, {len(running)} running ended "
                         f"(a rerun resumes them), {len(queued)} never started")


class _Live:
    """The sweep's running job processes; :meth:`stop` ends them (and their workers) and
    keeps the queued ones from starting."""

    def __init__(self) -> None:
        self.stopping = threading.Event()
        self._procs: dict[str, Any] = {}
        self._lock = threading.Lock()
        self._stopped: set[str] = set()
        self.finished: list[str] = []

    def start(self, job: Job, proc: Any) -> bool:
        with self._lock:
            if self.stopping.is_set():
                return False
            proc.start()
            self._procs[job.name] = proc
            return True

    def end(self, job: Job, ok: bool) -> None:
        with self._lock:
            self._procs.pop(job.name, None)
            if ok and not self.stopping.is_set():
                self.finished.append(job.name)

    def running(self) -> list[str]:
        with self._lock:
            return sorted(self._procs)

    def stop(self, grace_s: float = 5.0) -> list[str]:
        """End every running job (SIGTERM to its group, SIGKILL after ``grace_s``); the names
        of every job a stop has ended (a second call adds none and returns the same)."""
        with self._lock:
            self.stopping.set()
            procs = dict(self._procs)
            self._stopped.update(procs)
        for proc in procs.values():
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(proc.pid, signal.SIGTERM)
        deadline = time.monotonic() + grace_s
        for proc in procs.values():
            proc.join(max(0.0, deadline - time.monotonic()))
            if proc.is_alive():
                with contextlib.suppress(ProcessLookupError, PermissionError):
                    os.killpg(proc.pid, signal.SIGKILL)
                proc.join(5)
        return sorted(self._stopped)


def execute(job: Job, log_dir: str, live: _Live | None = None) -> tuple[str, int | None, float]:
    """Run a job in a new process, its output in ``<log_dir>/<job>.log``; (name, exit code
    or None when the sweep stopped before it started, seconds)."""
    t0 = time.perf_counter()
    proc = mp.get_context("spawn").Process(target=_job_main, args=(job, str(_log_path(job, log_dir))),
                                           name=f"sweep job {job.name}")
    if live is None:
        proc.start()
    elif not live.start(job, proc):
        return job.name, None, 0.0
    proc.join()
    if live is not None:
        live.end(job, proc.exitcode == 0)
    return job.name, int(proc.exitcode or 0), time.perf_counter() - t0


def execute_here(job: Job, log_dir: str) -> tuple[str, int, float]:
    """Run a job in this process (a Ray task), its output in its log; (name, exit code, seconds)."""
    t0 = time.perf_counter()
    rc = 0
    with _output_to(_log_path(job, log_dir)):
        try:
            run_job(job)
        except Exception as exc:  # noqa: BLE001  (any failure of the job: in its log, as its exit status)
            print(f"FAILED: {exc}\n{traceback.format_exc()}", flush=True)
            rc = 1
    return job.name, rc, time.perf_counter() - t0


def _local(jobs: list[Job], n: int, log_dir: str, report: Callable[[str, int, float], None],
           live: _Live | None = None) -> None:
    live = live or _Live()
    pool = ThreadPoolExecutor(max_workers=n)  # each job is a process: threads only wait
    try:
        for fut in as_completed([pool.submit(execute, j, log_dir, live) for j in jobs]):
            name, rc, seconds = fut.result()
            if rc is not None:
                report(name, rc, seconds)
    except BaseException:
        live.stop()
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _ray(jobs: list[Job], n: int, log_dir: str, report: Callable[[str, int, float], None],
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
        task = ray.remote(num_cpus=1)(execute_here)
        pending = {task.remote(j, log_dir): j for j in jobs}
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
    collect = [j for j in collect if not j.done()] if todo else []
    report(f"sweep: {len(work)} jobs, {len(work) - len(todo)} already done, {len(todo)} to run"
           + (f"; {len(collect)} demonstration set(s) to collect first" if collect else ""))
    failed: list[str] = []
    count = [0]
    log_dir = str(Path(outputs) / "runs" / "sweep-logs")
    live = _Live()

    def done(name: str, rc: int, seconds: float, total: int) -> None:
        count[0] += 1
        report(f"[{count[0]}/{total}] {name}: {'ok' if rc == 0 else f'FAILED (exit {rc})'} in {seconds:.0f} s")
        if rc != 0:
            failed.append(name)

    def on_term(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt(f"signal {signum}")

    in_main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, on_term) if in_main else None
    try:
        for stage in (collect, todo):
            if not stage:
                continue
            count[0] = 0
            total = len(stage)
            cb = lambda name, rc, s, total=total: done(name, rc, s, total)  # noqa: E731
            if backend == "local":
                _local(stage, jobs, log_dir, cb, live)
            else:
                _ray(stage, jobs, log_dir, cb, address)
            if failed and stage is collect:
                break  # training jobs need their demonstrations
    except KeyboardInterrupt:
        running = live.stop()
        finished = list(live.finished)
        queued = [j.name for j in (*collect, *todo) if j.name not in finished and j.name not in running
                  and not j.done()]
        raise SweepStopped(finished, running, queued) from None
    finally:
        if in_main:
            signal.signal(signal.SIGTERM, previous)
    results = [p for j in work for p in j.results if p.is_file()]
    return results, failed


def merged_tables(results: list[Path], baseline: str) -> str:
    """One comparison table per env and track over the clean results files
    (``tfp_bench.board.compare``), the baseline ``baseline`` where the sweep has it."""
    docs = [d for d in load_results(results) if not d.get("perturbation")]
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for d in docs:
        groups.setdefault((d["env"]["id"], d["track"]), []).append(d)
    out = []
    for (env, track), ds in sorted(groups.items()):
        base = baseline if any(d["agent"]["name"] == baseline for d in ds) else ds[0]["agent"]["name"]
        out += [f"## {env} ({track} track), against {base}", "", comparison_table(ds, base), ""]
    return "\n".join(out)
