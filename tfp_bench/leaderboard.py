"""The leaderboard: submitted results files under ``leaderboards/<track>/<env>/``, rendered
to ``leaderboards/LEADERBOARD.md`` and a static ``leaderboards/index.html`` (bar chart of
success with Wilson 95% error bars). Numbers from the paper are shown as separate
"reported" rows from ``leaderboards/reported.json``, marked as not run here.

A submission is validated (``tfp_bench.validation``), refused over an existing entry unless
``replace`` (and always when the existing entry is another agent's whose name has the same
file name), and refused when evaluated from a dirty working tree unless ``allow_dirty``;
dirty entries are flagged in the tables. An entry file that cannot be read or does not
validate is skipped, with a warning naming it, so one bad file never stops the rendering.
Whether a row is privileged comes from the agent (``privileged_of``), not the file.

Re-run checks (``tfp-bench verify``) are recorded in ``verified.json`` beside the entries::

    {"entries": {"<track>/<env>/<file>.json": {"file_sha256": ..., "verified": "<ISO date>",
                 "commit": "<git commit or null>", "seeds": [...], "episodes": k,
                 "checkpoint": "file" | "weights" | "recipe" (optional)}}}

and shown as "verified <date> @ <commit8>" for as long as the entry file's bytes keep that sha256
(", retrained" added where the checkpoint re-run was a retraining: matched by its weights or
its recipe, ``verify.find_checkpoint``).
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import html
import json
import os
import re
import stat
import unicodedata
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tfp_bench.envs import TRACKS
from tfp_bench.executor import SCHEDULES
from tfp_bench.io import write_json_atomic, write_text_atomic
from tfp_bench.validation import (MAX_FILE_BYTES, PERTURBED_MIN_EPISODES, PROTOCOL_EPISODES, is_count, is_iso_time,
                                  matches, or_null, privileged_of, show, validate_results)

__all__ = ["DEFAULT_DIR", "VERIFIED_FILE", "Entry", "LeaderboardWarning", "SubmissionError", "entry_path",
           "entry_paths", "load_entries", "load_entry_files", "load_verified", "md_cell", "privileged_of",
           "read_results", "record_verified", "render", "render_html", "render_markdown", "submit",
           "training_label", "verified_mark"]

DEFAULT_DIR = Path("leaderboards")  # under the working directory, as every output (see tfp_bench/outputs.py)
#: the file of re-run checks, in the leaderboard folder
VERIFIED_FILE = "verified.json"
_HEX64 = re.compile(r"[0-9a-f]{64}")


class SubmissionError(ValueError):
    """A results file the leaderboard rejects; ``problems`` lists every one."""

    def __init__(self, path: str, problems: list[str]) -> None:
        self.problems = problems
        super().__init__(f"{path} rejected:\n" + "\n".join(f"  - {q}" for q in problems))


class LeaderboardWarning(UserWarning):
    """A leaderboard file was skipped (unreadable or invalid); the rest still render."""


@dataclass(frozen=True)
class Entry:
    """One leaderboard entry: its file, parsed document and the sha256 of its bytes."""

    path: Path
    doc: dict[str, Any]
    file_sha256: str


# ------------------------------------------------------------------ files
def _slug(text: str) -> str:
    """``text`` with every run of characters outside letters, digits and ``_ . -`` as one ``_``."""
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", text)


def entry_path(doc: dict[str, Any], root: Path) -> Path:
    """Where ``submit`` files a (valid) results document under ``root``."""
    agent = doc["agent"]
    name = f"{_slug(agent['name'])}__{doc['executor']['schedule']}__{agent['config_hash'][:8]}"
    folder = root / doc["track"] / _slug(doc["env"]["id"])
    if doc.get("perturbation"):   # robustness runs sit apart from the clean tables
        return folder / "perturbed" / f"{name}__{_slug(doc['perturbation'].replace(':', '-'))}.json"
    return folder / f"{name}.json"


def _read_bytes(path: str | Path) -> bytes:
    """The bytes of a regular file of at most MAX_FILE_BYTES; SubmissionError otherwise.
    The size is checked before, and the read is bounded while, reading."""
    try:
        st = os.stat(path)
        if not stat.S_ISREG(st.st_mode):
            raise SubmissionError(str(path), ["(file): expected a regular file"])
        if st.st_size > MAX_FILE_BYTES:
            raise SubmissionError(str(path), [f"(file): expected at most {MAX_FILE_BYTES:,} bytes, "
                                              f"got {st.st_size:,}"])
        with open(path, "rb") as f:
            data = f.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise SubmissionError(str(path), [f"(file): cannot read: {exc}"]) from exc
    if len(data) > MAX_FILE_BYTES:
        raise SubmissionError(str(path), [f"(file): expected at most {MAX_FILE_BYTES:,} bytes, got more"])
    return data


def _parse(path: str | Path, data: bytes) -> Any:
    """The JSON value of a file's bytes; SubmissionError when they are not JSON."""
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise SubmissionError(str(path), [f"(file): expected UTF-8 text, got {str(exc)[:200]}"]) from exc
    try:
        return json.loads(text)
    except RecursionError as exc:
        raise SubmissionError(str(path), ["(file): cannot read JSON: nested too deeply"]) from exc
    except ValueError as exc:  # JSONDecodeError, an integer of too many digits
        raise SubmissionError(str(path), [f"(file): cannot read JSON: {str(exc)[:200]}"]) from exc


def read_results(path: str | Path) -> Any:
    """The parsed JSON of a results file (size-capped); SubmissionError when it cannot be read."""
    return _parse(path, _read_bytes(path))


def _existing_agent(dest: Path) -> dict[str, Any]:
    """The ``agent`` object of the entry file at ``dest`` ({} when it has none readable)."""
    try:
        doc = read_results(dest)
    except SubmissionError:
        return {}
    agent = doc.get("agent") if isinstance(doc, dict) else None
    return agent if isinstance(agent, dict) else {}


def _placement_problems(doc: dict[str, Any], dest: Path, replace: bool) -> list[str]:
    """Why the document may not go to ``dest``: an entry there of another agent, or of
    another config whose hash starts with the same 8 digits (both always refused), or an
    entry of the same agent and config without ``replace``."""
    if not dest.exists():
        return []
    agent, theirs = doc["agent"], _existing_agent(dest)
    name, their_name = agent["name"], theirs.get("name")
    if isinstance(their_name, str) and their_name != name:
        return [f"agent.name: {name!r} files as {dest.name}, which holds the entry of another agent, "
                f"{their_name!r}; expected a name that differs from it in more than characters outside "
                "letters, digits and _ . -"]
    their_hash = theirs.get("config_hash")
    if isinstance(their_hash, str) and their_hash != agent["config_hash"]:
        return [f"agent.config_hash: {agent['config_hash']} files as {dest.name}, which holds the entry of "
                f"another config, {their_hash}; expected a config whose hash differs in its first 8 digits"]
    if not replace:
        return [f"(entry): {dest} already exists; pass --replace to overwrite it"]
    return []


def _dirty_problems(doc: dict[str, Any], allow_dirty: bool) -> list[str]:
    """A problem for a run evaluated from a tree with uncommitted changes, unless allowed."""
    if doc["code"]["git_dirty"] is True and not allow_dirty:
        return ["code.git_dirty: the results were evaluated from a working tree with uncommitted changes; "
                "expected a clean tree (commit, then evaluate again), or pass --allow-dirty to submit it "
                "flagged as dirty"]
    return []


def submit(path: str | Path, root: Path = DEFAULT_DIR, min_episodes: int | None = None,
           replace: bool = False, allow_dirty: bool = False) -> Path:
    """Validate a results file and add it to the leaderboard; returns where it went.
    ``min_episodes`` (default: the protocol's 100, or ``PERTURBED_MIN_EPISODES`` for a
    run under a perturbation) is the fewest episodes accepted.

    Refused (SubmissionError listing every problem): a file over MAX_FILE_BYTES or not
    JSON, a document that does not validate, one evaluated from a dirty tree (unless
    ``allow_dirty``), one whose entry file exists (unless ``replace``) and one whose entry
    file holds another agent's entry (always)."""
    doc = read_results(path)
    if min_episodes is None:
        perturbed = isinstance(doc, dict) and bool(doc.get("perturbation"))
        min_episodes = PERTURBED_MIN_EPISODES if perturbed else PROTOCOL_EPISODES
    problems = validate_results(doc, min_episodes=min_episodes)
    if problems:
        raise SubmissionError(str(path), problems)
    dest = entry_path(doc, root)
    problems = _dirty_problems(doc, allow_dirty) + _placement_problems(doc, dest, replace)
    if problems:
        raise SubmissionError(str(path), problems)
    write_json_atomic(dest, doc)
    return dest


def entry_paths(root: Path = DEFAULT_DIR) -> list[Path]:
    """The entry files under ``<track>/<env>/``, sorted; other folders (``diagnostics/``) are not entries."""
    return sorted(q for track in TRACKS for q in (root / track).glob("*/*.json"))


def _skip(path: Path, problems: list[str], what: str) -> None:
    more = f" (and {len(problems) - 1} more problems)" if len(problems) > 1 else ""
    warnings.warn(f"{what} {path} skipped: {problems[0]}{more}", LeaderboardWarning, stacklevel=4)


def read_entries(paths: list[Path], check: Callable[[Any], list[str]] | None = None,
                 what: str = "leaderboard entry") -> list[Entry]:
    """The files of ``paths`` that read and pass ``check`` (a document's problems; default
    ``validate_results``), in order; every other file is skipped with a
    ``LeaderboardWarning`` naming it."""
    check = check or validate_results
    out = []
    for path in paths:
        try:
            data = _read_bytes(path)
            doc = _parse(path, data)
        except SubmissionError as exc:
            _skip(path, exc.problems, what)
            continue
        problems = check(doc)
        if problems:
            _skip(path, problems, what)
            continue
        out.append(Entry(path, doc, hashlib.sha256(data).hexdigest()))
    return out


def load_entry_files(root: Path = DEFAULT_DIR) -> list[Entry]:
    """The readable, valid entries in ``entry_paths`` order; every other file is skipped
    with a ``LeaderboardWarning`` naming it."""
    return read_entries(entry_paths(root))


def load_entries(root: Path = DEFAULT_DIR) -> list[dict[str, Any]]:
    """The parsed entries, in ``entry_paths`` order (unreadable or invalid ones skipped, with a warning)."""
    return [e.doc for e in load_entry_files(root)]


# ------------------------------------------------------------------ verified marks
_VERIFIED_CHECKS = {
    "file_sha256": (matches(_HEX64), "64 hex digits"),
    "verified": (is_iso_time, "an ISO 8601 date (e.g. 2026-12-14)"),
    "commit": (or_null(lambda v: isinstance(v, str) and 0 < len(v) <= 64), "a git commit string or null"),
    "seeds": (lambda v: isinstance(v, list) and all(map(is_count, v)), "an array of seeds"),
    "episodes": (is_count, "a non-negative integer"),
}
#: how the re-run's checkpoint was matched to the entry (absent from older records)
CHECKPOINT_MATCHES: tuple[str, ...] = ("file", "weights", "recipe")


def _record_problems(record: Any) -> list[str]:
    """Problems of one verified record."""
    if not isinstance(record, dict):
        return [f"expected an object, got {show(record)}"]
    out = []
    for key, (check, expected) in _VERIFIED_CHECKS.items():
        if key not in record:
            out.append(f"{key}: missing")
        elif not check(record[key]):
            out.append(f"{key}: expected {expected}, got {show(record[key])}")
    if "checkpoint" in record and record["checkpoint"] not in CHECKPOINT_MATCHES:
        out.append(f"checkpoint: expected one of {', '.join(CHECKPOINT_MATCHES)}, got {show(record['checkpoint'])}")
    return out


def _read_verified(root: Path) -> dict[str, Any]:
    """The ``entries`` object of ``verified.json`` ({} when there is none); ValueError when
    the file exists but is unreadable or has another shape."""
    path = Path(root) / VERIFIED_FILE
    if not path.exists():
        return {}
    try:
        doc = read_results(path)
    except SubmissionError as exc:
        raise ValueError(f"{path}: {exc.problems[0]}") from exc
    entries = doc.get("entries") if isinstance(doc, dict) else None
    if not isinstance(entries, dict):
        raise ValueError(f"{path}: expected an object with an 'entries' object, got {show(doc)}")
    return entries


def load_verified(root: Path = DEFAULT_DIR) -> dict[str, dict[str, Any]]:
    """Entry path (relative to ``root``, posix) -> its verified record. Tolerant: a missing
    file is empty; an unreadable one is empty with a warning; a malformed record is skipped
    with a warning."""
    try:
        entries = _read_verified(root)
    except ValueError as exc:
        warnings.warn(f"verified marks ignored: {exc}", LeaderboardWarning, stacklevel=2)
        return {}
    out = {}
    for key, record in entries.items():
        problems = _record_problems(record)
        if problems:
            warnings.warn(f"verified mark of {key!r} ignored: {problems[0]}", LeaderboardWarning, stacklevel=2)
            continue
        out[key] = record
    return out


def _entry_key(root: Path, entry: str | Path) -> str:
    """The posix path of an entry file relative to ``root``; ``entry`` is absolute, relative
    to the working directory, or relative to ``root``. ValueError unless it is an entry file."""
    root_abs = Path(root).resolve()
    candidates = [Path(entry)] if Path(entry).is_absolute() else [Path(entry), Path(root) / entry]
    for cand in candidates:
        try:
            rel = cand.resolve().relative_to(root_abs)
        except ValueError:
            continue
        if cand.resolve() in {p.resolve() for p in entry_paths(root)}:
            return rel.as_posix()
    raise ValueError(f"expected an entry file under {root}/<track>/<env>/, got {str(entry)!r}")


def record_verified(root: Path, entry_path: str | Path, record: dict[str, Any]) -> Path:
    """Record a successful re-run check of an entry in ``<root>/verified.json`` (written
    atomically); returns that path. ValueError when the record is malformed, its
    ``file_sha256`` is not the entry file's current one, or the existing file is unreadable
    (it is not overwritten then)."""
    problems = _record_problems(record)
    if problems:
        raise ValueError("verified record: " + "; ".join(problems))
    key = _entry_key(Path(root), entry_path)
    current = hashlib.sha256(_read_bytes(Path(root) / key)).hexdigest()
    if record["file_sha256"] != current:
        raise ValueError(f"verified record: file_sha256 {record['file_sha256']} is not the sha256 of {key} "
                         f"now ({current}); expected the hash of the file that was verified")
    entries = dict(_read_verified(Path(root)))
    entries[key] = dict(record)
    return write_json_atomic(Path(root) / VERIFIED_FILE, {"entries": entries})


def _iso_date(text: str) -> str:
    """The date part (YYYY-MM-DD) of a validated ISO date or date-time string."""
    try:
        return _dt.datetime.fromisoformat(text).date().isoformat()
    except (TypeError, ValueError):
        return "?"


def verified_mark(entry: Entry, verified: dict[str, dict[str, Any]], root: Path) -> str | None:
    """"verified <date> @ <commit8>" (", retrained" where the re-run used a retrained
    checkpoint) when ``verified`` holds a record of this entry's current bytes; None otherwise."""
    try:
        key = entry.path.resolve().relative_to(Path(root).resolve()).as_posix()
    except ValueError:
        return None
    record = verified.get(key)
    if record is None or record.get("file_sha256") != entry.file_sha256:
        return None
    commit = record.get("commit")
    retrained = ", retrained" if record.get("checkpoint") in ("weights", "recipe") else ""
    return f"verified {_iso_date(record['verified'])} @ {commit[:8] if isinstance(commit, str) else '?'}{retrained}"


# ------------------------------------------------------------------ rows
def training_label(agent_config: dict[str, Any]) -> str:
    """How a learned agent was trained, from its results config: optimiser steps, mode, the
    training seed (when recorded), the first 8 hex digits of its dataset's sha256 and, when
    not the default 1, the sampling noise scale it was evaluated with (``-`` for agents
    with no training)."""
    train = agent_config.get("train") if isinstance(agent_config, dict) else None
    if not isinstance(train, dict) or not is_count(train.get("steps")):
        return "-"
    steps = train["steps"]
    label = f"{steps // 1000}k steps" if steps % 1000 == 0 else f"{steps} steps"
    mode = train.get("mode", "eatb")
    if mode != "eatb":
        label += f" ({mode})"
    seed = train.get("seed")
    label += f", seed {seed}" if is_count(seed) else ""
    sha = agent_config.get("dataset_sha256")
    label += f", data {sha[:8]}" if isinstance(sha, str) else ""
    noise = agent_config.get("noise_scale")
    if isinstance(noise, (int, float)) and not isinstance(noise, bool):
        label += f", noise {noise:g}"
    return label


def _entry_row(entry: Entry, verified: dict[str, dict[str, Any]], root: Path) -> dict[str, Any]:
    """The table row of a valid entry."""
    doc, s, code = entry.doc, entry.doc["summary"], entry.doc["code"]
    return {
        "agent": doc["agent"]["name"], "privileged": privileged_of(doc),
        "rate": 100 * s["success_rate"], "low": 100 * s["wilson95"][0], "high": 100 * s["wilson95"][1],
        "episodes": s["episodes"], "executor": doc["executor"]["schedule"],
        "training": training_label(doc["agent"]["config"]), "date": _iso_date(doc["created"]),
        "commit": (code["git_commit"] or "?")[:8], "dirty": code["git_dirty"] is True,
        "verified": verified_mark(entry, verified, root), "reported": False}


_REPORTED_KEYS = {"track": str, "env_id": str, "agent": str, "source": str, "rate": (int, float)}


def _reported_rows(root: Path) -> list[dict[str, Any]]:
    """The paper's numbers from ``reported.json`` (absent: none; unreadable: none, with a warning)."""
    path = root / "reported.json"
    if not path.exists():
        return []
    try:
        rows = read_results(path).get("rows")
    except (SubmissionError, AttributeError) as exc:
        warnings.warn(f"{path} skipped: {exc}", LeaderboardWarning, stacklevel=2)
        return []
    out = []
    for r in rows if isinstance(rows, list) else []:
        if not (isinstance(r, dict) and all(isinstance(r.get(k), t) for k, t in _REPORTED_KEYS.items())):
            warnings.warn(f"{path}: row skipped, expected the keys {', '.join(_REPORTED_KEYS)}, got {show(r)}",
                          LeaderboardWarning, stacklevel=2)
            continue
        out.append({"track": r["track"], "env_id": r["env_id"], "agent": r["agent"], "rate": r["rate"],
                    "low": r.get("low"), "high": r.get("high"), "episodes": r.get("episodes"), "executor": "-",
                    "training": "-", "date": "-", "commit": "-", "dirty": False, "privileged": False,
                    "verified": None, "reported": True, "source": r["source"]})
    return out


_SCHEDULE_ORDER = {name: i for i, name in enumerate(sorted(SCHEDULES, key=lambda s: s != "adaptive"))}


def _rows(root: Path) -> dict[str, dict[str, list[dict[str, Any]]]]:
    """track -> env id -> rows: measured ones grouped by executor schedule (the protocol's
    ``adaptive`` first, then ``full``, ``random``, ``jitter``), best first in each group;
    then reported ones."""
    out: dict[str, dict[str, list[dict[str, Any]]]] = {}
    verified = load_verified(root)
    for entry in load_entry_files(root):
        out.setdefault(entry.doc["track"], {}).setdefault(entry.doc["env"]["id"], []).append(
            _entry_row(entry, verified, root))
    for r in _reported_rows(root):
        out.setdefault(r.pop("track"), {}).setdefault(r.pop("env_id"), []).append(r)
    for envs in out.values():
        for rows in envs.values():
            rows.sort(key=lambda r: (r["reported"], _SCHEDULE_ORDER.get(r["executor"], len(_SCHEDULE_ORDER)),
                                     -r["rate"]))
    return out


# ------------------------------------------------------------------ rendering
def _fmt(v: Any) -> str:
    return f"{v:.1f}" if isinstance(v, (int, float)) and not isinstance(v, bool) else "-"


def _plain(text: str) -> str:
    """One line of visible text: line breaks, control and format characters (bidi
    overrides, zero-width marks) become spaces."""
    return "".join(" " if unicodedata.category(ch) in ("Cc", "Cf", "Zl", "Zp") else ch for ch in str(text))


_MD_SPECIAL = re.compile(r"([\\`*_\[\]|~])")


def md_cell(value: Any) -> str:
    """A markdown table cell showing ``value`` as plain text: one line, HTML escaped, and the
    characters that make tables, emphasis, code or links (``| * _ ` [ ] ~ \\``) backslash-escaped."""
    return _MD_SPECIAL.sub(r"\\\1", html.escape(_plain(value), quote=True))


def _agent_label(r: dict[str, Any]) -> str:
    """The agent column: the name, with the privileged or reported note."""
    if r["reported"]:
        return f"*{md_cell(r['agent'])} (reported: {md_cell(r['source'])})*"
    return md_cell(r["agent"]) + (" (privileged reference)" if r["privileged"] else "")


def _md_row(r: dict[str, Any]) -> str:
    ci = "-" if r["low"] is None or r["high"] is None else f"[{_fmt(r['low'])}, {_fmt(r['high'])}]"
    commit = md_cell(r["commit"]) + ("+dirty" if r["dirty"] else "")
    cells = [_agent_label(r), _fmt(r["rate"]), ci, md_cell(r["episodes"] or "-"), md_cell(r["executor"]),
             md_cell(r["training"]), md_cell(r["date"]), commit, md_cell(r["verified"] or "-")]
    return "| " + " | ".join(cells) + " |"


def render_markdown(root: Path = DEFAULT_DIR) -> str:
    lines = ["# tfp-bench leaderboard", "",
             "Generated by `tfp-bench leaderboard` from the results files in this folder. "
             "Success in percent with Wilson 95% intervals over the protocol's test seeds. "
             "Rows marked *reported* are numbers printed in the TFP paper, **not run here** "
             "(the A1 rows come from a real robot, not this simulation). "
             "A commit marked *+dirty* was evaluated from a working tree with uncommitted changes; "
             "*verified* names the date and commit of the last `tfp-bench verify` that re-ran "
             "seeds of the entry and got the same episodes (*retrained*: with a checkpoint trained again, "
             "not the recorded file).", ""]
    for track, envs in sorted(_rows(root).items()):
        for env_id, rows in sorted(envs.items()):
            lines += [f"## {md_cell(env_id)} — {md_cell(track)} track", "",
                      "| agent | success % | 95% CI | episodes | executor | training | date | commit | verified |",
                      "|---|---|---|---|---|---|---|---|---|"]
            lines += [_md_row(r) for r in rows]
            lines.append("")
    from tfp_bench.robustness import render_robustness_markdown

    return "\n".join(lines + render_failures_markdown(root) + render_robustness_markdown(root))


def render_failures_markdown(root: Path = DEFAULT_DIR) -> list[str]:
    """The failure-tag section: per env and track, each entry's failed episodes by tag
    (``tfp_bench.failures``), for the entries that have failed episodes."""
    from tfp_bench.failures import failure_cells, failure_counts
    from tfp_bench.results import FAILURE_TAGS

    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for entry in load_entry_files(root):
        if failure_counts(entry.doc):
            groups.setdefault((entry.doc["track"], entry.doc["env"]["id"]), []).append(entry.doc)
    if not groups:
        return []
    lines = ["## Failure tags", "",
             "Failed episodes of each entry by the env's failure tag (Stage: wrong phase or forgotten progress; "
             "Repeat: a completed subtask repeated; Target: wrong object or placement; Exec: a low-level grasp, "
             "placement or contact failure), with their share of the failures; the most frequent in bold. "
             "The TFP paper's real-robot table marks the same four tags.", ""]
    for (track, env_id), docs in sorted(groups.items()):
        docs.sort(key=lambda d: (_SCHEDULE_ORDER.get(d["executor"]["schedule"], 9), -d["summary"]["success_rate"],
                                 d["agent"]["name"]))
        lines += [f"### {md_cell(env_id)} — {md_cell(track)} track", "",
                  "| agent | executor | training | success / n | " + " | ".join(FAILURE_TAGS) + " |",
                  "|---|---|---|---|" + "---|" * len(FAILURE_TAGS)]
        for d in docs:
            s = d["summary"]
            lines.append(f"| {md_cell(d['agent']['name'])} | {md_cell(d['executor']['schedule'])} | "
                         f"{md_cell(training_label(d['agent']['config']))} | {s['successes']}/{s['episodes']} | "
                         + " | ".join(failure_cells(d)) + " |")
        lines.append("")
    return lines


def _plot_label(r: dict[str, Any]) -> str:
    """A plot's row label (plain text; the plot escapes it): name, then reported /
    privileged / training / dirty / verified notes; ``$`` escaped from matplotlib's mathtext."""
    if r["reported"]:
        text = _plain(r["agent"]) + " (reported)"
    else:
        text = _plain(r["agent"]) + (" (privileged reference)" if r["privileged"] else "")
        text += f" [{_plain(r['training'])}]" if r["training"] != "-" else ""
        text += " [dirty]" if r["dirty"] else ""
        text += f" [{_plain(r['verified'])}]" if r["verified"] else ""
    return text.replace("$", r"\$")


def _figure(i: int, kind: str, svg: str, caption: str) -> str:
    return (f"<figure class='plot' id='plot-{i}' data-kind='{kind}'>{svg}"
            f"<figcaption>{html.escape(caption)}</figcaption></figure>")


def _gain_results(root: Path) -> list[dict[str, Any]]:
    """The committed write-gain analyses (``analyses/**/gains.json``), unreadable ones skipped with a warning."""
    out = []
    for path in sorted((root / "analyses").glob("**/gains.json")):
        try:
            doc = read_results(path)
            if isinstance(doc, dict) and isinstance(doc.get("curve"), dict) and doc.get("curve_shuffled"):
                out.append(doc)
        except SubmissionError as exc:
            warnings.warn(f"{path} skipped: {exc}", LeaderboardWarning, stacklevel=2)
    return out


def render_html(root: Path = DEFAULT_DIR) -> str:
    """index.html: the plots of ``tfp_bench.plots`` (matplotlib, inline SVG), one success
    plot per env and track, the executor's intervals, the committed gain analyses."""
    from tfp_bench.plots import dt_plot, gains_plot, success_plot

    parts = ["<!doctype html><html><head><meta charset='utf-8'><title>tfp-bench leaderboard</title>",
             "<style>body{font-family:sans-serif;max-width:900px;margin:2em auto}"
             "figure{margin:1em 0}figcaption{font-size:small;color:#444}</style></head><body>",
             "<h1>tfp-bench leaderboard</h1><p>Success (%) with Wilson 95% error bars, coloured by executor "
             "schedule. Grey bars are numbers reported in the TFP paper, not run here. [dirty]: evaluated from a "
             "working tree with uncommitted changes; [verified ...]: seeds re-run by tfp-bench verify gave the "
             "same episodes (retrained: with a checkpoint trained again). LEADERBOARD.md has the tables.</p>"]
    n = 0
    for track, envs in sorted(_rows(root).items()):
        for env_id, rows in sorted(envs.items()):
            parts.append(f"<h2>{html.escape(_plain(env_id))} &mdash; {html.escape(_plain(track))} track</h2>")
            labelled = [{**r, "label": _plot_label(r)} for r in rows]
            title = f"{_plain(env_id)} ({_plain(track)})".replace("$", r"\$")
            parts.append(_figure(n, "success", success_plot(labelled, title),
                                 f"{len(rows)} rows: " + ", ".join(_plain(r["agent"]) for r in rows)))
            n += 1
    dts: dict[str, list[float]] = {}
    for entry in load_entry_files(root):
        dts.setdefault(entry.doc["executor"]["schedule"], []).extend(
            float(e["dt_mean"]) for e in entry.doc["episodes"] if isinstance(e.get("dt_mean"), (int, float)))
    if any(dts.values()):
        parts.append("<h2>Executor intervals</h2>")
        parts.append(_figure(n, "dt", dt_plot({k: v for k, v in dts.items() if v}),
                             "per-episode mean dt of every measured episode, by executor schedule"))
        n += 1
    gains = _gain_results(root)
    if gains:
        parts.append("<h2>Write-gain event alignment</h2>")
        parts.append(_figure(n, "gains", gains_plot(gains), "tfp-bench analyze gains, committed under analyses/"))
    parts.append("</body></html>")
    return "\n".join(parts)


def render(root: Path = DEFAULT_DIR) -> tuple[Path, Path]:
    """Write LEADERBOARD.md and index.html; return their paths."""
    md_path = write_text_atomic(root / "LEADERBOARD.md", render_markdown(root) + "\n")
    html_path = write_text_atomic(root / "index.html", render_html(root) + "\n")
    return md_path, html_path
