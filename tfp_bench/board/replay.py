"""Verify a results file by re-running it: resolve its agent and checkpoint, re-run some
of its seeds through the same executor, and compare each episode's record exactly.

Evaluation is deterministic (the same seed gives the same episode on the same code), so a
record that differs means the file does not come from that agent, that checkpoint or this
code. What is compared per episode: ``success``, ``steps`` and ``queries``.

The checkpoint is looked for among the given files and folders (:func:`find_checkpoint`):
the file whose sha256 the entry records; else a tfp-bench checkpoint whose weights have
the entry's ``weights_sha256`` (a retraining: its file differs, as its training log holds
timings); else, for an entry that records no weights hash (written before it was
recorded), a checkpoint of the entry's recipe (the same policy config, training config and
dataset), whose episodes then decide. Training settings that change only what is logged
(``LOG_ONLY_FIELDS``) are left out of both comparisons of config.
"""

from __future__ import annotations

import datetime as _dt
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tfp_bench.agents.checkpoint import load_checkpoint, recipe, weights_sha256
from tfp_bench.agents.registry import check_agent_class, resolve_agent
from tfp_bench.board.leaderboard import SubmissionError, entry_paths, read_results, record_verified, render
from tfp_bench.board.schema import validate_results
from tfp_bench.harness.executor import ExecutorConfig
from tfp_bench.harness.results import code_version, config_hash, file_sha256
from tfp_bench.harness.session import Session
from tfp_bench.training.config import LOG_ONLY_FIELDS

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
        checkpoint: the checkpoint file used, or None.
        commit: the code version the episodes were re-run with.
        found_by: how the checkpoint was matched to the entry: ``file`` (its sha256),
            ``weights`` (the weights' sha256) or ``recipe`` (see :func:`find_checkpoint`).
    """

    seeds: list[int]
    mismatches: dict[int, dict[str, tuple[Any, Any]]] = field(default_factory=dict)
    checkpoint: str | None = None
    commit: dict[str, Any] = field(default_factory=dict)
    found_by: str | None = None

    @property
    def ok(self) -> bool:
        return not self.mismatches


def comparable(config: Any) -> Any:
    """An agent config without its training's ``LOG_ONLY_FIELDS`` (which do not change the
    weights): the form in which a re-run's config is compared with a file's."""
    if not isinstance(config, dict) or not isinstance(config.get("train"), dict):
        return config
    return {**config, "train": {k: v for k, v in config["train"].items() if k not in LOG_ONLY_FIELDS}}


def _files(candidates: Iterable[str | Path]) -> list[Path]:
    """The files among ``candidates`` (files, or folders searched for ``*.pt``), in order."""
    out: list[Path] = []
    for c in map(Path, candidates):
        out += [p for p in (sorted(c.rglob("*.pt")) if c.is_dir() else [c]) if p.is_file()]
    return out


def find_checkpoint(doc: dict[str, Any], candidates: Iterable[str | Path]) -> tuple[Path, str]:
    """The checkpoint of results document ``doc`` among ``candidates`` and how it was
    matched: ``file`` (the recorded checkpoint sha256), ``weights`` (a tfp-bench
    checkpoint of the same agent, env and track whose weights have the recorded
    ``weights_sha256``) or ``recipe`` (where the document records no weights hash: such a
    checkpoint whose policy config, training config and dataset hash are the document's,
    up to the training's ``LOG_ONLY_FIELDS``).
    VerificationError says what was looked for, and names a checkpoint of the recipe whose
    weights differ (a retraining that did not give the same weights)."""
    candidates = list(candidates)
    agent = doc["agent"]
    files = _files(candidates)
    path = next((p for p in files if file_sha256(p) == agent["checkpoint_sha256"]), None)
    if path is not None:
        return path, "file"
    want_weights = agent.get("weights_sha256")
    config = agent.get("config") if isinstance(agent.get("config"), dict) else {}
    want_recipe = config_hash(comparable({k: config.get(k) for k in ("policy", "train", "dataset_sha256")}))
    differing: list[str] = []
    for p in files:
        try:
            ck = load_checkpoint(p, agent=agent["name"], env_id=doc["env"]["id"], track=doc["track"])
        except ValueError:  # another agent's, env's or track's checkpoint, or not a tfp-bench one
            continue
        weights = ck.get("weights_sha256") or weights_sha256(ck["state_dict"])
        if want_weights is not None and weights == want_weights:
            return p, "weights"
        if config_hash(comparable(recipe(ck))) == want_recipe:
            if want_weights is None:
                return p, "recipe"
            differing.append(f"{p} (weights sha256 {weights[:12]}...)")
    where = ", ".join(map(str, candidates)) or "no given paths"
    if differing:
        raise VerificationError(
            f"the file's checkpoint (sha256 {agent['checkpoint_sha256'][:12]}..., weights {want_weights[:12]}...) is "
            f"not among {where}; {', '.join(differing)} was trained from the same recipe but its weights differ "
            "(trained with other code, torch or device?), so it cannot reproduce these episodes")
    raise VerificationError(f"the file's checkpoint (sha256 {agent['checkpoint_sha256'][:12]}...) is not among "
                            f"{where}, by file, weights or recipe; pass --checkpoint PATH")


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
    searched for the document's checkpoint (:func:`find_checkpoint`)."""
    name = doc["agent"]["name"]
    cls = check_agent_class(name, resolve_agent(name))
    options: dict[str, Any] = {}
    path, found_by = None, None
    if doc["agent"].get("checkpoint_sha256") is not None:
        path, found_by = find_checkpoint(doc, checkpoints)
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
        built, recorded = session.agent.config(), doc["agent"].get("config")
        if config_hash(built) != doc["agent"]["config_hash"] and (
                path is None or config_hash(comparable(built)) != config_hash(comparable(recorded))):
            raise VerificationError(f"agent {name!r} as built here has config hash "
                                    f"{config_hash(built)}, the file records "
                                    f"{doc['agent']['config_hash']}: not the agent that produced it")
        if bool(session.agent.privileged) != bool(doc["agent"].get("privileged")):
            raise VerificationError(f"agent {name!r} is {'' if session.agent.privileged else 'not '}privileged, "
                                    f"the file says privileged: {doc['agent'].get('privileged')}")
        out = Verification(seeds=list(seeds), checkpoint=None if path is None else str(path), commit=code_version(),
                           found_by=found_by)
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
    try:
        doc = read_results(path)
    except SubmissionError as exc:
        raise ValueError(f"{path}: cannot read a results file ({'; '.join(exc.problems)})") from exc
    problems = validate_results(doc, min_episodes=1)
    if problems:
        raise ValueError(f"{path} is not a valid results file: " + "; ".join(problems[:5]))
    return doc


def mark_verified(path: str | Path, root: Path, report: Verification) -> Path | None:
    """After a re-run that agreed, mark ``path`` verified in ``<root>/verified.json`` and
    render the leaderboard again, when ``path`` is one of ``root``'s entries; the
    verified file's path, or None for a file that is not an entry there."""
    path = Path(path)
    if not report.ok or not root.is_dir() or path.resolve() not in {p.resolve() for p in entry_paths(root)}:
        return None
    rel = path.resolve().relative_to(root.resolve()).as_posix()
    record = {"file_sha256": file_sha256(path), "seeds": report.seeds, "episodes": len(report.seeds),
              "commit": report.commit.get("git_commit"),
              "verified": _dt.datetime.now(_dt.timezone.utc).date().isoformat()}
    if report.found_by is not None:
        record["checkpoint"] = report.found_by
    out = record_verified(root, rel, record)
    render(root)
    return out
