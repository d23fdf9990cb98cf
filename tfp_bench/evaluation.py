"""Evaluation runs: N episodes of one agent on one env from the protocol's test seeds,
parallel across worker processes, each episode's record written atomically as it
finishes, resumable after a kill (finished seeds are skipped, none repeated or lost).

Run folder layout::

    <out>/run.json               what is evaluated (env, track, agent, its config hash and
                                 checkpoint sha256, executor): a resumed run must match it
    <out>/episodes/<seed>.json   one record per finished episode
    <out>/results.json           the assembled results (written last)
"""

from __future__ import annotations

import json
import multiprocessing as mp
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tfp_bench.envs import check_obs_mode
from tfp_bench.executor import ExecutorConfig
from tfp_bench.io import write_json_atomic
from tfp_bench.protocol import test_seeds
from tfp_bench.results import EPISODE_FIELDS, build_results, code_version, config_hash, file_sha256


@dataclass(frozen=True)
class EvalConfig:
    """One evaluation run.

    Attributes:
        env_id, agent, track: what is evaluated (``track`` is the obs mode).
        episodes: number of test seeds (the first ``episodes`` of the protocol's list).
        executor: the shared executor's settings.
        workers: worker processes (1 runs in this process).
        agent_options: passed to the agent's context (e.g. a checkpoint).
    """

    env_id: str
    agent: str
    track: str = "state"
    episodes: int = 100
    executor: ExecutorConfig = field(default_factory=ExecutorConfig)
    workers: int = 1
    agent_options: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        check_obs_mode(self.env_id, self.track)  # unknown env ids and tracks fail before anything runs
        if self.episodes < 1:
            raise ValueError(f"EvalConfig.episodes must be >= 1, got {self.episodes}")
        if self.workers < 1:
            raise ValueError(f"EvalConfig.workers must be >= 1, got {self.workers}")


_SESSION = None  # per worker process


def _init_worker(cfg: EvalConfig) -> None:
    global _SESSION
    import torch

    from tfp_bench.harness import Session

    torch.set_num_threads(1)  # one core per worker: no oversubscription

    _SESSION = Session.build(cfg.env_id, cfg.track, cfg.agent, cfg.executor, cfg.agent_options)


def _run_seed(seed: int) -> dict[str, Any]:
    record, _ = _SESSION.run_episode(seed)
    return record


def load_records(out: Path) -> dict[int, dict[str, Any]]:
    """Finished episode records of a run folder, by seed (corrupt files are ignored and
    their episodes re-run)."""
    records = {}
    for p in sorted((out / "episodes").glob("*.json")):
        try:
            rec = json.loads(p.read_text())
        except (OSError, json.JSONDecodeError):
            continue
        if all(k in rec for k in EPISODE_FIELDS):
            records[int(rec["seed"])] = rec
    return records


def run_identity(cfg: EvalConfig, agent: Any) -> dict[str, Any]:
    """What makes two runs' episodes interchangeable: env, track, agent name, agent config
    hash, checkpoint sha256 and executor settings (not the episode count)."""
    return json.loads(json.dumps({  # as it reads back from run.json
        "env_id": cfg.env_id, "track": cfg.track, "agent": cfg.agent, "agent_config_hash": config_hash(agent.config()),
        "checkpoint_sha256": file_sha256(agent.checkpoint_path()), "executor": cfg.executor.to_dict()}))


def check_run_folder(out: Path, identity: dict[str, Any], n_records: int) -> None:
    """Refuse to resume a run folder whose episodes came from a different run; write the
    identity of a new one."""
    path = out / "run.json"
    if path.exists():
        try:
            stored = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise ValueError(f"run folder {out}: cannot read {path.name} ({exc}); delete the folder or pick "
                             "another --out") from exc
        diff = sorted(k for k in set(stored) | set(identity) if stored.get(k) != identity.get(k))
        if diff:
            parts = [f"{k}: folder has {stored.get(k)!r}, this run has {identity.get(k)!r}"
                     for k in diff if k != "executor"] + (["executor settings differ"] if "executor" in diff else [])
            detail = "; ".join(parts)
            raise ValueError(f"run folder {out} holds {n_records} episode(s) of a different run ({detail}); "
                             "evaluate into another --out, or delete the folder to start over")
        return
    if n_records:
        raise ValueError(f"run folder {out} holds {n_records} episode(s) but no {path.name}, so they cannot be "
                         "checked against this run; evaluate into another --out, or delete the folder")
    write_json_atomic(path, identity)


def evaluate(cfg: EvalConfig, out: str | Path,
             on_episode: Callable[[dict[str, Any]], None] | None = None) -> dict[str, Any]:
    """Run (or resume) an evaluation into folder ``out``; return the results document."""
    from tfp_bench.harness import Session  # builds the agent early: bad names fail fast

    out = Path(out)
    code = code_version()  # the code the episodes run with, read before they run
    seeds = test_seeds(cfg.episodes)
    done = load_records(out)
    todo = [s for s in seeds if s not in done]
    probe = Session.build(cfg.env_id, cfg.track, cfg.agent, cfg.executor, cfg.agent_options)
    try:
        check_run_folder(out, run_identity(cfg, probe.agent), len(done))
    except ValueError:
        probe.close()
        raise

    def finish(rec: dict[str, Any]) -> None:
        write_json_atomic(out / "episodes" / f"{rec['seed']}.json", rec)
        done[rec["seed"]] = rec
        if on_episode is not None:
            on_episode(rec)

    if cfg.workers == 1 or len(todo) <= 1:
        for s in todo:
            finish(probe.run_episode(s)[0])
    else:
        ctx = mp.get_context("spawn")
        with ProcessPoolExecutor(max_workers=cfg.workers, mp_context=ctx, initializer=_init_worker,
                                 initargs=(cfg,)) as pool:
            futures = [pool.submit(_run_seed, s) for s in todo]
            for fut in as_completed(futures):
                finish(fut.result())
    agent = probe.agent
    results = build_results(
        env_id=cfg.env_id, max_episode_steps=int(probe.chunked.env.spec.max_episode_steps),
        track=cfg.track, agent_name=cfg.agent, agent_config=agent.config(),
        checkpoint=agent.checkpoint_path(), privileged=agent.privileged,
        executor_params=cfg.executor.to_dict(), control_dt=probe.chunked.control_dt,
        seeds=seeds, episodes=[done[s] for s in seeds], code=code)
    probe.close()
    write_json_atomic(out / "results.json", results)
    return results
