"""What one evaluation run is (:class:`EvalConfig`) and what makes two runs' episodes
interchangeable (:func:`run_identity`, stored as a run folder's ``run.json``)."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tfp_bench.agents.base import Agent
from tfp_bench.core.seeds import MAX_TEST_EPISODES, test_seeds
from tfp_bench.envs import check_obs_mode
from tfp_bench.envs.perturbation import parse_perturbation
from tfp_bench.harness.executor import ExecutorConfig
from tfp_bench.harness.memory_trace import has_trace
from tfp_bench.harness.results import config_hash, file_sha256
from tfp_bench.harness.video import has_video


@dataclass(frozen=True)
class EvalConfig:
    """One evaluation run.

    Attributes:
        env_id, agent, track: what is evaluated (``track`` is the obs mode).
        episodes: number of test seeds (the first ``episodes`` of the protocol's list).
        executor: the shared executor's settings.
        workers: worker processes (1 runs in this process).
        agent_options: passed to the agent's context (e.g. a checkpoint).
        perturbation: ``"dim:level"`` applied to every episode (``tfp_bench.envs.perturbation``),
            or None for the clean benchmark.
        record_memory: write each episode's memory trace into the run folder (a finished
            episode without one is run again; the episodes themselves are unchanged).
        video: film the first ``video`` test seeds of the run (a finished one without its
            video is run again).
    """

    env_id: str
    agent: str
    track: str = "state"
    episodes: int = 100
    executor: ExecutorConfig = field(default_factory=ExecutorConfig)
    workers: int = 1
    agent_options: dict[str, Any] = field(default_factory=dict)
    perturbation: str | None = None
    record_memory: bool = False
    video: int = 0

    def __post_init__(self) -> None:
        p = parse_perturbation(self.perturbation)
        object.__setattr__(self, "perturbation", None if p is None else p.name)
        check_obs_mode(self.env_id, self.track)  # unknown env ids and tracks fail before anything runs
        if not 1 <= self.episodes <= MAX_TEST_EPISODES:
            raise ValueError(f"EvalConfig.episodes must be in [1, {MAX_TEST_EPISODES}] (a results file holds at "
                             f"most {MAX_TEST_EPISODES} episodes), got {self.episodes}")
        if self.workers < 1:
            raise ValueError(f"EvalConfig.workers must be >= 1, got {self.workers}")
        if isinstance(self.video, bool) or not isinstance(self.video, int) or self.video < 0:
            raise ValueError(f"EvalConfig.video must be an integer >= 0 (episodes to film), got {self.video!r}")

    def filmed(self, seed: int) -> bool:
        """Whether ``seed``'s episode is filmed (one of the first ``video`` test seeds)."""
        return self.video > 0 and int(seed) in test_seeds(min(self.video, self.episodes))  # a few seeds: a list

    def outputs_missing(self, out: Path, seed: int) -> bool:
        """Whether a finished episode lacks an output this run asks for (its trace or video)."""
        return (self.record_memory and not has_trace(out, seed)) or (self.filmed(seed) and not has_video(out, seed))


def run_identity(cfg: EvalConfig, agent: Agent) -> dict[str, Any]:
    """What makes two runs' episodes interchangeable: env, track, agent name, agent config
    hash, checkpoint sha256 and executor settings (not the episode count)."""
    identity = {"env_id": cfg.env_id, "track": cfg.track, "agent": cfg.agent,
                "agent_config_hash": config_hash(agent.config()),
                "checkpoint_sha256": file_sha256(agent.checkpoint_path()), "executor": cfg.executor.to_dict()}
    if cfg.perturbation is not None:   # clean runs keep the identity their folders were written with
        identity["perturbation"] = cfg.perturbation
    return json.loads(json.dumps(identity))  # as it reads back from run.json
