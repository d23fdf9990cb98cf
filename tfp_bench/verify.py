"""Verify a results file by re-running it: resolve its agent and checkpoint, re-run some
of its seeds through the same executor, and compare each episode's record exactly.

Evaluation is deterministic (the same seed gives the same episode on the same code), so a
record that differs means the file does not come from that agent, that checkpoint or this
code. What is compared per episode: ``success``, ``steps`` and ``queries``.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tfp_bench.agent import check_agent_class, resolve_agent
from tfp_bench.executor import ExecutorConfig
from tfp_bench.results import code_version, config_hash, file_sha256

COMPARED: tuple[str, ...] = ("success", "steps", "queries")


class VerificationError(ValueError):
    """A results file that cannot be re-run (its agent or checkpoint cannot be found, or its
    agent's config is not the one recorded)."""


@dataclass(frozen=True)
class Verification:
    """The outcome of :func:`verify`.

    Attributes:
        seeds: the seeds re-run, in order.
        mismatches: seed -> {field: (recorded, re-run)} for every episode that differs.
        checkpoint: the checkpoint file used (found by its sha256), or None.
        commit: the code version the episodes were re-run with.
    """

    seeds: list[int]
    mismatches: dict[int, dict[str, tuple[Any, Any]]] = field(default_factory=dict)
    checkpoint: str | None = None
    commit: dict[str, Any] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return not self.mismatches


def find_by_sha256(sha256: str, candidates: Iterable[str | Path]) -> Path | None:
    """The first file among ``candidates`` (files, or folders searched for ``*.pt``) whose
    sha256 is ``sha256``."""
    for c in candidates:
        c = Path(c)
        for p in sorted(c.rglob("*.pt")) if c.is_dir() else [c]:
            if p.is_file() and file_sha256(p) == sha256:
                return p
    return None


def draw_seeds(seeds: list[int], k: int, draw_seed: int) -> list[int]:
    """``k`` of ``seeds`` drawn without replacement by ``draw_seed`` (all when k >= len)."""
    if k < 1:
        raise ValueError(f"number of episodes to verify must be >= 1, got {k}")
    if k >= len(seeds):
        return list(seeds)
    idx = np.random.default_rng(draw_seed).choice(len(seeds), size=k, replace=False)
    return [int(seeds[i]) for i in sorted(idx)]


def verify(doc: dict[str, Any], seeds: list[int], checkpoints: Iterable[str | Path] = (),
           on_episode=None) -> Verification:
    """Re-run ``seeds`` of results document ``doc``; ``checkpoints`` are files or folders
    searched for the checkpoint whose sha256 the document records."""
    from tfp_bench.harness import Session

    name = doc["agent"]["name"]
    cls = check_agent_class(name, resolve_agent(name))
    options: dict[str, Any] = {}
    sha = doc["agent"].get("checkpoint_sha256")
    path = None
    if sha is not None:
        path = find_by_sha256(sha, checkpoints)
        if path is None:
            raise VerificationError(f"the file's checkpoint (sha256 {sha[:12]}...) is not among "
                                    f"{', '.join(map(str, checkpoints)) or 'no given paths'}; pass --checkpoint PATH")
        options["checkpoint"] = str(path)
    elif cls.uses_checkpoint:
        raise VerificationError(f"agent {name!r} loads a checkpoint, but the file records none "
                                "(a file from another agent relabelled?)")
    config = doc["agent"].get("config")
    noise = config.get("noise_scale") if isinstance(config, dict) else None
    if noise is not None:  # a learned agent evaluated with a non-default sampling noise
        options["noise_scale"] = noise
    by_seed = {int(e["seed"]): e for e in doc["episodes"]}
    unknown = [s for s in seeds if s not in by_seed]
    if unknown:
        raise VerificationError(f"seeds {unknown} are not in the file")
    executor = ExecutorConfig(**doc["executor"]["params"])
    # a perturbed entry is re-run under its perturbation (each episode's draw is compared too)
    session = Session.build(doc["env"]["id"], doc["track"], name, executor, options, doc.get("perturbation"))
    try:
        if config_hash(session.agent.config()) != doc["agent"]["config_hash"]:
            raise VerificationError(f"agent {name!r} as built here has config hash "
                                    f"{config_hash(session.agent.config())}, the file records "
                                    f"{doc['agent']['config_hash']}: not the agent that produced it")
        if bool(session.agent.privileged) != bool(doc["agent"].get("privileged")):
            raise VerificationError(f"agent {name!r} is {'' if session.agent.privileged else 'not '}privileged, "
                                    f"the file says privileged: {doc['agent'].get('privileged')}")
        out = Verification(seeds=list(seeds), checkpoint=None if path is None else str(path), commit=code_version())
        for s in seeds:
            record, _ = session.run_episode(s)
            keys = COMPARED + (("perturbation",) if "perturbation" in by_seed[s] else ())
            diff = {k: (by_seed[s].get(k), record.get(k)) for k in keys if by_seed[s].get(k) != record.get(k)}
            if diff:
                out.mismatches[s] = diff
            if on_episode is not None:
                on_episode(s, not diff)
    finally:
        session.close()
    return out


def load_document(path: str | Path) -> dict[str, Any]:
    """A results file that passes the schema checks (any episode count), or ValueError."""
    from tfp_bench.leaderboard import SubmissionError, read_results
    from tfp_bench.validation import validate_results

    try:
        doc = read_results(path)
    except SubmissionError as exc:
        raise ValueError(f"{path}: cannot read a results file ({'; '.join(exc.problems)})") from exc
    problems = validate_results(doc, min_episodes=1)
    if problems:
        raise ValueError(f"{path} is not a valid results file: " + "; ".join(problems[:5]))
    return doc
