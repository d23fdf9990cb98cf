"""Verified marks: what ``tfp-bench verify`` vouches for, and the evidence behind it.

A mark sits in ``<root>/verified.json``::

    {"entries": {"<track>/<env>/<file>.json": {
        "file_sha256": "<the entry's sha256>", "verified": "<ISO date>", "commit": "<git commit or null>",
        "checks": {"replay": {"episodes": k, "of": n},
                   "fresh": {"episodes": m, "successes": s, "p_value": p}},
        "evidence": "verification/<track>/<env>/<file>.json", "evidence_sha256": "<its sha256>",
        "checkpoint": "file" | "weights" | "recipe"}}}        # optional

``replay``: k of the entry's n seeds were re-run and every per-episode field came out the
same; ``fresh`` (optional): m seeds drawn at verification time, never published before,
gave s successes, and Fisher's exact test of s/m against the entry's rate gave ``p_value``
(at least ``FRESH_ALPHA``). The evidence file is the re-run itself (every re-run episode's
record, the fresh seeds and the salt of their agent streams, the code version), so anyone
can read what the mark claims and re-run it.

A mark is shown only while the entry's bytes keep ``file_sha256``, its evidence file is
there with ``evidence_sha256``, names the same entry digest and agrees with the mark's
counts. Any other mark, a hand-written one included, is refused (:func:`load_marks` lists
it with the reason; ``tfp-bench leaderboard`` exits 1 naming it).

Whether an entry can be re-run here at all is :func:`rerun_obstacle` (a served agent, code
from outside the package, a learned agent without a checkpoint): such entries are shown
apart, as not verifiable.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

from tfp_bench.agents.registry import available_agents, is_learned, names_outside_code
from tfp_bench.board.entries import HEX64, VERIFIED_FILE, Entry, SubmissionError, entry_paths, read_bytes, read_results
from tfp_bench.board.schema import is_count, is_iso_time, matches, or_null, show
from tfp_bench.core.io import write_json_atomic

#: the folder of evidence files, in the leaderboard folder
EVIDENCE_DIR = "verification"
#: the least p-value of the fresh-seed check that passes (an honest entry fails it 1% of the time)
FRESH_ALPHA = 0.01
#: how the re-run's checkpoint was matched to the entry
CHECKPOINT_MATCHES: tuple[str, ...] = ("file", "weights", "recipe")

_MARK_CHECKS = {
    "file_sha256": (matches(HEX64), "64 hex digits"),
    "verified": (is_iso_time, "an ISO 8601 date (e.g. 2026-12-14)"),
    "commit": (or_null(lambda v: isinstance(v, str) and 0 < len(v) <= 64), "a git commit string or null"),
    "checks": (lambda v: isinstance(v, dict), "an object with 'replay' (and optionally 'fresh')"),
    "evidence": (lambda v: isinstance(v, str) and v.startswith(EVIDENCE_DIR + "/") and ".." not in v.split("/"),
                 f"a path under {EVIDENCE_DIR}/"),
    "evidence_sha256": (matches(HEX64), "64 hex digits"),
}


def _is_fraction(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and 0.0 <= v <= 1.0


def mark_problems(record: Any) -> list[str]:
    """Problems of one mark's shape (its evidence is checked by :func:`load_marks`)."""
    if not isinstance(record, dict):
        return [f"expected an object, got {show(record)}"]
    out = []
    for key, (check, expected) in _MARK_CHECKS.items():
        if key not in record:
            out.append(f"{key}: missing")
        elif not check(record[key]):
            out.append(f"{key}: expected {expected}, got {show(record[key])}")
    if "checkpoint" in record and record["checkpoint"] not in CHECKPOINT_MATCHES:
        out.append(f"checkpoint: expected one of {', '.join(CHECKPOINT_MATCHES)}, got {show(record['checkpoint'])}")
    checks = record.get("checks")
    if isinstance(checks, dict):
        replay, fresh = checks.get("replay"), checks.get("fresh")
        if not (isinstance(replay, dict) and is_count(replay.get("episodes")) and is_count(replay.get("of"))
                and 0 < replay["episodes"] <= replay["of"]):
            out.append(f"checks.replay: expected {{'episodes': k, 'of': n}} with 0 < k <= n, got {show(replay)}")
        if fresh is not None and not (isinstance(fresh, dict) and is_count(fresh.get("episodes"))
                                      and is_count(fresh.get("successes")) and fresh["successes"] <= fresh["episodes"]
                                      and _is_fraction(fresh.get("p_value")) and fresh["p_value"] >= FRESH_ALPHA):
            out.append(f"checks.fresh: expected {{'episodes', 'successes', 'p_value' >= {FRESH_ALPHA}}}, got {show(fresh)}")
        unknown = sorted(set(checks) - {"replay", "fresh"})
        if unknown:
            out.append(f"checks: unknown check(s) {', '.join(unknown)}")
    return out


def evidence_key(entry_key: str) -> str:
    """The evidence file of an entry, relative to the leaderboard folder."""
    return f"{EVIDENCE_DIR}/{entry_key}"


def _sha256(path: Path) -> str:
    return hashlib.sha256(read_bytes(path)).hexdigest()


def _evidence_problem(root: Path, key: str, record: dict[str, Any]) -> str | None:
    """Why the mark's evidence does not back it, or None."""
    path = Path(root) / record["evidence"]
    if record["evidence"] != evidence_key(key):
        return f"its evidence is {record['evidence']!r}, expected {evidence_key(key)!r}"
    try:
        if _sha256(path) != record["evidence_sha256"]:
            return f"{record['evidence']} does not have the recorded sha256 (edited after verification?)"
        doc = read_results(path)
    except (SubmissionError, OSError) as exc:
        return f"its evidence {record['evidence']} cannot be read ({exc})"
    if not isinstance(doc, dict) or doc.get("entry_sha256") != record["file_sha256"]:
        return f"{record['evidence']} vouches for another version of the entry"
    replay, fresh = doc.get("replay"), doc.get("fresh")
    want = record["checks"]
    if not (isinstance(replay, dict) and isinstance(replay.get("records"), list)
            and len(replay["records"]) == want["replay"]["episodes"] and not replay.get("mismatches")):
        return f"{record['evidence']} does not hold {want['replay']['episodes']} identical replayed episodes"
    if "fresh" in want:
        ok = (isinstance(fresh, dict) and isinstance(fresh.get("records"), list)
              and len(fresh["records"]) == want["fresh"]["episodes"]
              and sum(bool(r.get("success")) for r in fresh["records"] if isinstance(r, dict))
              == want["fresh"]["successes"])
        if not ok:
            return f"{record['evidence']} does not hold the fresh-seed episodes the mark counts"
    return None


def load_marks(root: Path) -> tuple[dict[str, dict[str, Any]], dict[str, str]]:
    """(entry key -> its mark, for the marks that stand; entry key -> why it was refused).
    A missing ``verified.json`` has no marks; an unreadable one refuses every mark in it."""
    path = Path(root) / VERIFIED_FILE
    if not path.exists():
        return {}, {}
    try:
        doc = read_results(path)
    except SubmissionError as exc:
        return {}, {VERIFIED_FILE: exc.problems[0]}
    entries = doc.get("entries") if isinstance(doc, dict) else None
    if not isinstance(entries, dict):
        return {}, {VERIFIED_FILE: f"expected an object with an 'entries' object, got {show(doc)}"}
    current = {p.resolve().relative_to(Path(root).resolve()).as_posix(): p for p in entry_paths(root)}
    marks, refused = {}, {}
    for key, record in entries.items():
        problems = mark_problems(record)
        if problems:
            refused[key] = "; ".join(problems[:3])
        elif key not in current:
            refused[key] = "no such entry"
        elif _sha256(current[key]) != record["file_sha256"]:
            refused[key] = "the entry changed since it was verified"
        elif (why := _evidence_problem(Path(root), key, record)) is not None:
            refused[key] = why
        else:
            marks[key] = record
    return marks, refused


def entry_key(root: Path, entry: str | Path) -> str:
    """The posix path of an entry file relative to ``root``; ``entry`` is absolute, relative
    to the working directory, or relative to ``root``. ValueError unless it is an entry file."""
    root_abs = Path(root).resolve()
    candidates = [Path(entry)] if Path(entry).is_absolute() else [Path(entry), Path(root) / entry]
    entries = {p.resolve() for p in entry_paths(root)}
    for cand in candidates:
        try:
            rel = cand.resolve().relative_to(root_abs)
        except ValueError:
            continue
        if cand.resolve() in entries:
            return rel.as_posix()
    raise ValueError(f"expected an entry file under {root}/<track>/<env>/, got {str(entry)!r}")


class MarkKept(ValueError):
    """A check weaker than the standing mark of the same entry: the mark and its evidence
    are kept (a spot check never replaces a full replay, nor a replay alone a fresh check)."""


def _check_sizes(checks: dict[str, Any]) -> tuple[int, int]:
    """(replayed episodes, fresh episodes) of a mark's ``checks``."""
    fresh = checks.get("fresh")
    return int(checks["replay"]["episodes"]), int(fresh["episodes"]) if isinstance(fresh, dict) else 0


def weaker_than(checks: dict[str, Any], standing: dict[str, Any]) -> bool:
    """Whether ``checks`` re-ran fewer of the entry's seeds, or fewer fresh ones, than a
    standing mark's ``checks``.

    Example:
        >>> full = {"replay": {"episodes": 100, "of": 100}, "fresh": {"episodes": 30}}
        >>> weaker_than({"replay": {"episodes": 6, "of": 100}}, full), weaker_than(full, full)
        (True, False)
    """
    (replay, fresh), (old_replay, old_fresh) = _check_sizes(checks), _check_sizes(standing)
    return replay < old_replay or fresh < old_fresh


def write_mark(root: Path, entry: str | Path, record: dict[str, Any], evidence: dict[str, Any]) -> Path:
    """Write an entry's evidence, then its mark in ``<root>/verified.json`` (each atomically);
    returns the latter's path. ``record`` is the mark without ``evidence`` and
    ``evidence_sha256``, which are filled in. ValueError when the mark is malformed, does
    not describe the evidence, or ``file_sha256`` is not the entry's current digest;
    :class:`MarkKept` (nothing written) when the entry's standing mark checked more."""
    key = entry_key(Path(root), entry)
    current = _sha256(Path(root) / key)
    if record.get("file_sha256") != current:
        raise ValueError(f"verified record: file_sha256 {record.get('file_sha256')} is not the sha256 of {key} "
                         f"now ({current}); expected the hash of the file that was verified")
    standing = load_marks(Path(root))[0].get(key)
    if standing is not None and isinstance(record.get("checks"), dict) and "replay" in record["checks"] \
            and weaker_than(record["checks"], standing["checks"]):
        raise MarkKept(f"kept the standing mark of {key} ({mark_text(standing)}): this check re-ran fewer "
                       f"episodes ({mark_text(record)})")
    ev_key = evidence_key(key)
    ev_path = write_json_atomic(Path(root) / ev_key, {**evidence, "entry": key, "entry_sha256": current})
    full = {**record, "evidence": ev_key, "evidence_sha256": _sha256(ev_path)}
    problems = mark_problems(full) or ([why] if (why := _evidence_problem(Path(root), key, full)) else [])
    if problems:
        raise ValueError("verified record: " + "; ".join(problems))
    try:
        doc = read_results(Path(root) / VERIFIED_FILE) if (Path(root) / VERIFIED_FILE).exists() else {"entries": {}}
    except SubmissionError as exc:
        raise ValueError(f"{Path(root) / VERIFIED_FILE}: {exc.problems[0]} (not overwritten)") from exc
    entries = doc.get("entries") if isinstance(doc, dict) else None
    if not isinstance(entries, dict):
        raise ValueError(f"{Path(root) / VERIFIED_FILE}: expected an object with an 'entries' object, got "
                         f"{show(doc)} (not overwritten)")
    entries = {**entries, key: full}
    return write_json_atomic(Path(root) / VERIFIED_FILE, {"entries": entries})


def mark_text(record: dict[str, Any] | None) -> str | None:
    """The table cell of a mark: ``verified <date> @ <commit8>: replay k/n, fresh s/m``
    (``, retrained`` where the checkpoint was retrained), or None."""
    if record is None:
        return None
    commit = record.get("commit")
    replay, fresh = record["checks"]["replay"], record["checks"].get("fresh")
    checks = f"replay {replay['episodes']}/{replay['of']}"
    if fresh is not None:
        checks += f", fresh {fresh['successes']}/{fresh['episodes']}"
    retrained = ", retrained" if record.get("checkpoint") in ("weights", "recipe") else ""
    date = str(record["verified"])[:10]
    return f"verified {date} @ {commit[:8] if isinstance(commit, str) else '?'}: {checks}{retrained}"


def rerun_obstacle(doc: dict[str, Any]) -> str | None:
    """Why an entry cannot be re-run here (so it can never be verified), or None."""
    agent = doc.get("agent") if isinstance(doc, dict) else None
    name = str(agent.get("name")) if isinstance(agent, dict) else ""
    if name == "remote":
        return "a served agent: its server is not part of the entry"
    if names_outside_code(name):
        return f"code from outside tfp-bench ({name})"
    if name not in available_agents() and not is_learned(name):
        return f"agent {name!r} is not installed here"
    if is_learned(name) and not agent.get("checkpoint_sha256"):
        return "a learned agent whose file records no checkpoint"
    return None


def evidence_document(report: Any, fresh: Any | None, code: dict[str, Any]) -> dict[str, Any]:
    """The evidence of a verification: the replay's records and the fresh check's."""
    out: dict[str, Any] = {"code": code, "replay": {"seeds": list(report.seeds), "records": report.records,
                                                    "mismatches": {str(s): d for s, d in report.mismatches.items()}}}
    if fresh is not None:
        out["fresh"] = {"seeds": fresh.seeds, "salt": str(fresh.salt), "records": fresh.records,
                        "entry_successes": fresh.entry_successes, "entry_episodes": fresh.entry_episodes,
                        "p_value": fresh.p_value, "alpha": FRESH_ALPHA}
    return json.loads(json.dumps(out, default=str))
