"""Verify a results file by re-running it: resolve its agent and checkpoint, re-run some
of its seeds through the same executor, and compare each episode's record exactly.

Evaluation is deterministic (the same seed gives the same episode on the same code), so a
record that differs means the file does not come from that agent, that checkpoint or this
code. Every per-episode field is compared (:func:`episode_diff`). Besides the replay,
:func:`fresh_check` runs the agent on seeds drawn at verification time (published nowhere)
and tests that its success rate agrees with the entry's: an agent that recognises the
public test episodes cannot pass it. ``mark_verified`` records both, with their evidence
(``tfp_bench.board.marks``).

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
import json
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tfp_bench.agents.checkpoint import load_checkpoint, recipe, weights_sha256
from tfp_bench.agents.registry import check_agent_class, names_outside_code, resolve_agent
from tfp_bench.board.leaderboard import SubmissionError, entry_paths, read_results, render
from tfp_bench.board.marks import FRESH_ALPHA, evidence_document, write_mark
from tfp_bench.board.schema import validate_results
from tfp_bench.core.seeds import fresh_seeds
from tfp_bench.core.stats import fisher_exact
from tfp_bench.harness.executor import ExecutorConfig
from tfp_bench.harness.results import EPISODE_FIELDS, code_version, config_hash, file_sha256
from tfp_bench.harness.session import Session
from tfp_bench.training.config import LOG_ONLY_FIELDS

class VerificationError(ValueError):
    """A results file that cannot be re-run (its agent or checkpoint cannot be found, or its
    agent's config is not the one recorded)."""


@dataclass(frozen=True)
class Verification:
    """The outcome of :func:`verify`.

    Attributes:
        seeds: the seeds re-run, in order.
        mismatches: seed -> {field: (recorded, re-run)} for every episode that differs.
        records: the re-run episodes' records, in order.
        checkpoint: the checkpoint file used, or None.
        commit: the code version the episodes were re-run with.
        found_by: how the checkpoint was matched to the entry: ``file`` (its sha256),
            ``weights`` (the weights' sha256) or ``recipe`` (see :func:`find_checkpoint`).
    """

    seeds: list[int]
    mismatches: dict[int, dict[str, tuple[Any, Any]]] = field(default_factory=dict)
    records: list[dict[str, Any]] = field(default_factory=list)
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


#: stands for a field one record lacks (None is a value a field can hold)
_MISSING = object()


def _normal(record: dict[str, Any]) -> dict[str, Any]:
    """A re-run record as a results file holds it (JSON's types)."""
    return json.loads(json.dumps(record))


def episode_diff(recorded: dict[str, Any], rerun: dict[str, Any]) -> dict[str, tuple[Any, Any]]:
    """field -> (recorded, re-run) for every per-episode field the file records (or must)
    that differs: success, steps, queries, the dt statistics, failure tag, stage, task,
    init state, the perturbation's draw. An optional field the file lacks (written before
    it was recorded) is not compared."""
    rerun = _normal(rerun)
    return {k: (recorded.get(k), rerun.get(k)) for k in sorted(set(recorded) | set(EPISODE_FIELDS))
            if recorded.get(k, _MISSING) != rerun.get(k, _MISSING)}



def _session(doc: dict[str, Any], checkpoints: Iterable[str | Path], trust_code: bool
             ) -> tuple[Session, Path | None, str | None]:
    """The entry's agent, checkpoint, executor and perturbation built again, checked against
    what the file records."""
    name = doc["agent"]["name"]
    if names_outside_code(name) and not trust_code:
        raise VerificationError(f"the file names agent {name!r}: re-running it imports and runs that module. "
                                "Pass --trust-code to allow it (only for code you trust)")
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
    except BaseException:
        session.close()
        raise
    return session, path, found_by


def verify(doc: dict[str, Any], seeds: list[int], checkpoints: Iterable[str | Path] = (),
           on_episode=None, trust_code: bool = False) -> Verification:
    """Re-run ``seeds`` of results document ``doc`` and compare every per-episode field
    (:func:`episode_diff`); ``checkpoints`` are files or folders searched for the
    document's checkpoint (:func:`find_checkpoint`). An agent named by a module outside
    the package is imported only with ``trust_code``."""
    by_seed = {int(e["seed"]): e for e in doc["episodes"]}
    unknown = [s for s in seeds if s not in by_seed]
    if unknown:
        raise VerificationError(f"seeds {unknown} are not in the file")
    session, path, found_by = _session(doc, checkpoints, trust_code)
    try:
        out = Verification(seeds=list(seeds), checkpoint=None if path is None else str(path), commit=code_version(),
                           found_by=found_by)
        for s in seeds:
            record, _ = session.run_episode(s)
            out.records.append(_normal(record))
            diff = episode_diff(by_seed[s], record)
            if diff:
                out.mismatches[s] = diff
            if on_episode is not None:
                on_episode(s, not diff)
    finally:
        session.close()
    return out


@dataclass(frozen=True)
class FreshCheck:
    """The outcome of :func:`fresh_check`: the entry's success rate on seeds nobody knew.

    Attributes:
        seeds: the fresh seeds, in order; salt: mixed into the agent's streams.
        records: each episode's record; successes: how many succeeded.
        entry_successes, entry_episodes: the entry's counts.
        p_value: Fisher's exact test of the two rates (``ok`` when >= ``FRESH_ALPHA``).
    """

    seeds: list[int]
    salt: int
    records: list[dict[str, Any]]
    entry_successes: int
    entry_episodes: int

    @property
    def successes(self) -> int:
        return sum(bool(r["success"]) for r in self.records)

    @property
    def p_value(self) -> float:
        return fisher_exact(self.entry_successes, self.entry_episodes, self.successes, len(self.records))

    @property
    def ok(self) -> bool:
        return self.p_value >= FRESH_ALPHA


def fresh_check(doc: dict[str, Any], n: int, rng: np.random.Generator, checkpoints: Iterable[str | Path] = (),
                on_episode=None, trust_code: bool = False) -> FreshCheck:
    """Run the entry's agent on ``n`` seeds drawn by ``rng`` that no protocol publishes
    (``core.seeds.fresh_seeds``), its random streams salted by ``rng`` too, and compare the
    success rate with the entry's. An agent that recognises published episodes (and, say,
    replays the expert's moves for them) succeeds on the entry's seeds but not here."""
    seeds = fresh_seeds(n, rng)
    salt = int(rng.integers(1, 2**63))
    session, _, _ = _session(doc, checkpoints, trust_code)
    session.salt = salt
    records = []
    try:
        for s in seeds:
            record, _ = session.run_episode(s)
            records.append(_normal(record))
            if on_episode is not None:
                on_episode(s, bool(record["success"]))
    finally:
        session.close()
    wins = sum(bool(e["success"]) for e in doc["episodes"])
    return FreshCheck(seeds=seeds, salt=salt, records=records, entry_successes=wins,
                      entry_episodes=len(doc["episodes"]))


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


def mark_verified(path: str | Path, root: Path, report: Verification, fresh: FreshCheck | None = None
                  ) -> Path | None:
    """After a re-run that agreed (and a fresh-seed check that passed, when given), write the
    evidence and the mark of ``path`` in ``root`` (``board.marks``) and render the
    leaderboard again, when ``path`` is one of ``root``'s entries; the marks file's path,
    or None for a file that is not an entry there (or checks that did not pass)."""
    path = Path(path)
    if not report.ok or (fresh is not None and not fresh.ok) or not root.is_dir() \
            or path.resolve() not in {p.resolve() for p in entry_paths(root)}:
        return None
    checks: dict[str, Any] = {"replay": {"episodes": len(report.seeds), "of": len(read_results(path)["seeds"])}}
    if fresh is not None:
        checks["fresh"] = {"episodes": len(fresh.records), "successes": fresh.successes, "p_value": fresh.p_value}
    record = {"file_sha256": file_sha256(path), "commit": report.commit.get("git_commit"), "checks": checks,
              "verified": _dt.datetime.now(_dt.timezone.utc).date().isoformat()}
    if report.found_by is not None:
        record["checkpoint"] = report.found_by
    out = write_mark(root, path, record, evidence_document(report, fresh, report.commit))
    render(root)
    return out
