"""The leaderboard's robustness view: entries evaluated under a perturbation
(``<track>/<env>/perturbed/*.json``), success per dimension and level with Wilson
intervals beside the same agent's clean entry, the pooled total over every perturbed
episode (LIBERO-plus's "total"), the unweighted mean over dimensions (the TFP paper's
"average") and its drop against clean; then the paper's LIBERO-plus rows as reported
(``reported.json`` key ``robustness``)."""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tfp_bench.board.entries import (DEFAULT_DIR, Entry, LeaderboardWarning, SubmissionError, load_entry_files, md_cell,
                                     read_entries, read_results, training_label)
from tfp_bench.board.schema import PERTURBED_MIN_EPISODES, show, validate_results
from tfp_bench.core.stats import wilson_interval
from tfp_bench.envs import TRACKS

#: the paper's LIBERO-plus columns, in its order
REPORTED_COLUMNS: tuple[str, ...] = ("noise", "light", "background", "avg")


@dataclass
class AgentRobustness:
    """One agent's results on one env and track: its clean summary (None when it has no
    clean entry) and (successes, episodes) per dimension and level."""

    label: str
    clean: tuple[int, int] | None = None
    cells: dict[str, dict[int, tuple[int, int]]] = field(default_factory=dict)

    def pooled(self, dim: str | None = None) -> tuple[int, int]:
        """(successes, episodes) over one dimension's levels, or over every condition."""
        cells = [c for d, levels in self.cells.items() if dim in (None, d) for c in levels.values()]
        return sum(s for s, _ in cells), sum(n for _, n in cells)

    def mean_over_dimensions(self) -> float:
        """The unweighted mean (%) of each dimension's pooled success rate."""
        rates = [100.0 * s / n for s, n in (self.pooled(d) for d in self.cells) if n]
        return sum(rates) / len(rates)


def perturbed_entry_paths(root: Path = DEFAULT_DIR) -> list[Path]:
    return sorted(q for track in TRACKS for q in (root / track).glob("*/perturbed/*.json"))


def load_perturbed_entries(root: Path = DEFAULT_DIR) -> list[Entry]:
    """The valid perturbed entries (each must name its perturbation); others are skipped
    with a ``LeaderboardWarning``."""
    return read_entries(perturbed_entry_paths(root), _perturbed_problems, "perturbed entry")


def _perturbed_problems(doc: Any) -> list[str]:
    problems = validate_results(doc, min_episodes=PERTURBED_MIN_EPISODES)
    if not problems and not doc.get("perturbation"):
        problems = ["no perturbation recorded (a clean entry belongs in the env's folder)"]
    return problems


def _key(doc: dict[str, Any]) -> tuple[str, str, str, str]:
    """What makes perturbed and clean results one agent's: name, config hash, schedule and
    the checkpoint's sha256 (a retrained checkpoint of the same config is another agent)."""
    a = doc["agent"]
    return a["name"], a["config_hash"], doc["executor"]["schedule"], a.get("checkpoint_sha256") or "-"


def robustness(root: Path = DEFAULT_DIR) -> dict[tuple[str, str], list[AgentRobustness]]:
    """(track, env id) -> the agents with perturbed entries there, by name."""
    clean = {(e.doc["track"], e.doc["env"]["id"], *_key(e.doc)): e.doc["summary"] for e in load_entry_files(root)}
    groups: dict[tuple[str, str], dict[tuple[str, str, str, str], AgentRobustness]] = {}
    for e in load_perturbed_entries(root):
        doc = e.doc
        where = (doc["track"], doc["env"]["id"])
        key = _key(doc)
        label = f"{doc['agent']['name']} ({training_label(doc['agent']['config'])}, {key[2]}, checkpoint {key[3][:8]})"
        agent = groups.setdefault(where, {}).setdefault(key, AgentRobustness(label))
        s = clean.get((*where, *key))
        if s is not None:
            agent.clean = (int(s["successes"]), int(s["episodes"]))
        dim, level = doc["perturbation"].split(":")
        agent.cells.setdefault(dim, {})[int(level)] = (int(doc["summary"]["successes"]),
                                                       int(doc["summary"]["episodes"]))
    return {w: sorted(a.values(), key=lambda r: r.label) for w, a in sorted(groups.items())}


def _cell(s: int, n: int) -> str:
    ci = wilson_interval(s, n)
    return f"{100.0 * s / n:.1f} [{100 * ci.low:.1f}, {100 * ci.high:.1f}] ({n})"


def _reported(root: Path) -> list[dict[str, Any]]:
    path = root / "reported.json"
    if not path.exists():
        return []
    try:
        rows = read_results(path).get("robustness") or []
    except (SubmissionError, AttributeError) as exc:
        warnings.warn(f"{path} skipped: {exc}", LeaderboardWarning, stacklevel=2)
        return []
    good = []
    for r in rows if isinstance(rows, list) else []:
        if isinstance(r, dict) and isinstance(r.get("agent"), str) and all(
                isinstance(r.get(c), (int, float)) for c in REPORTED_COLUMNS):
            good.append(r)
        else:
            warnings.warn(f"{path}: robustness row skipped, expected agent and {', '.join(REPORTED_COLUMNS)}, "
                          f"got {show(r)}", LeaderboardWarning, stacklevel=2)
    return good


def render_robustness_markdown(root: Path = DEFAULT_DIR) -> list[str]:
    """The robustness section's lines (none when there is nothing to show)."""
    groups, reported = robustness(root), _reported(root)
    if not groups and not reported:
        return []
    lines = ["# Robustness (perturbations at run time)", "",
             "Success in percent, Wilson 95% interval and episodes, per perturbation dimension and level "
             "(`tfp-bench run --perturb DIM:LEVEL`; levels are bands of physical magnitude, see the README). "
             "*pooled*: every perturbed episode of the agent; *mean*: the unweighted mean over dimensions; "
             "*drop*: clean minus mean, in points.", ""]
    for (track, env_id), agents in groups.items():
        levels = sorted({lv for a in agents for d in a.cells.values() for lv in d})
        lines += [f"## {md_cell(env_id)} — {md_cell(track)} track", "",
                  "| agent | dimension | " + " | ".join(f"level {lv}" for lv in levels) + " | dimension pooled |",
                  "|---|---|" + "---|" * (len(levels) + 1)]
        for a in agents:
            for dim in sorted(a.cells):
                cells = [_cell(*a.cells[dim][lv]) if lv in a.cells[dim] else "-" for lv in levels]
                lines.append(f"| {md_cell(a.label)} | {dim} | " + " | ".join(cells) + f" | {_cell(*a.pooled(dim))} |")
        lines += ["", "| agent | clean | pooled | mean over dimensions | drop |", "|---|---|---|---|---|"]
        for a in agents:
            mean = a.mean_over_dimensions()
            clean = _cell(*a.clean) if a.clean else "-"
            drop = f"{100.0 * a.clean[0] / a.clean[1] - mean:.1f}" if a.clean else "-"
            lines.append(f"| {md_cell(a.label)} | {clean} | {_cell(*a.pooled())} | {mean:.1f} | {drop} |")
        lines.append("")
    if reported:
        lines += ["## LIBERO-plus — reported in the TFP paper (not run here)", "",
                  "| agent | " + " | ".join(REPORTED_COLUMNS) + " | source |", "|---|" + "---|" * (len(REPORTED_COLUMNS) + 1)]
        lines += [f"| *{md_cell(r['agent'])}* | " + " | ".join(f"{r[c]:g}" for c in REPORTED_COLUMNS)
                  + f" | {md_cell(r.get('source', '-'))} |" for r in reported]
        lines.append("")
    return lines
