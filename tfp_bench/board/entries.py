"""Leaderboard entries: where a results file goes under ``leaderboards/<track>/<env>/``,
submitting one (validated by ``tfp_bench.board.schema``; refused over an existing entry
unless ``replace``, and always over another agent's with the same file name; refused from
a dirty tree unless ``allow_dirty``), reading them back (a file that cannot be read or
does not validate is skipped with a warning, so one bad file never stops a rendering), and
the cells the rendered tables share."""

from __future__ import annotations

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

from tfp_bench.board.schema import MAX_FILE_BYTES, PERTURBED_MIN_EPISODES, PROTOCOL_EPISODES, is_count, validate_results
from tfp_bench.core.io import write_json_atomic
from tfp_bench.envs import TRACKS

DEFAULT_DIR = Path("leaderboards")  # under the working directory, as every output (see tfp_bench/pipeline/outputs.py)
#: the file of re-run checks, in the leaderboard folder
VERIFIED_FILE = "verified.json"
HEX64 = re.compile(r"[0-9a-f]{64}")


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


def read_bytes(path: str | Path) -> bytes:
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
    return _parse(path, read_bytes(path))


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
            data = read_bytes(path)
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


def plain_text(text: str) -> str:
    """One line of visible text: line breaks, control and format characters (bidi
    overrides, zero-width marks) become spaces."""
    return "".join(" " if unicodedata.category(ch) in ("Cc", "Cf", "Zl", "Zp") else ch for ch in str(text))


_MD_SPECIAL = re.compile(r"([\\`*_\[\]|~])")


def md_cell(value: Any) -> str:
    """A markdown table cell showing ``value`` as plain text: one line, HTML escaped, and the
    characters that make tables, emphasis, code or links (``| * _ ` [ ] ~ \\``) backslash-escaped."""
    return _MD_SPECIAL.sub(r"\\\1", html.escape(plain_text(value), quote=True))
