"""The leaderboard: submitted results files under ``leaderboards/<track>/<env>/``, rendered
to ``leaderboards/LEADERBOARD.md`` and a static ``leaderboards/index.html`` (bar chart of
success with Wilson 95% error bars). Numbers from the paper are shown as separate
"reported" rows from ``leaderboards/reported.json``, marked as not run here.

A submission is validated (``tfp_bench.board.schema``), refused over an existing entry unless
``replace`` (and always when the existing entry is another agent's whose name has the same
file name), and refused when evaluated from a dirty working tree unless ``allow_dirty``;
dirty entries are flagged in the tables. An entry file that cannot be read or does not
validate is skipped, with a warning naming it, so one bad file never stops the rendering.
Whether a row is privileged comes from the agent (``privileged_of``), not the file.

Re-run checks (``tfp-bench verify``) are marks in ``verified.json`` with their evidence in
``verification/`` (``tfp_bench.board.marks``), shown as "verified <date> @ <commit8>: replay
k/n, fresh s/m" while the entry's bytes and the evidence are the ones vouched for; any other
mark is refused with a warning. Entries that cannot be re-run here (``marks.rerun_obstacle``)
are listed apart.

The front page's results table (``render_headline``) is generated too: ``render`` rewrites the
block between ``README_START`` and ``README_END`` of the ``README.md`` beside the leaderboard
folder (``root.parent / "README.md"``), only there and only in a README that has both markers.
"""

from __future__ import annotations

import datetime as _dt
import html
import warnings
from pathlib import Path
from typing import Any

from tfp_bench.agents.memory import memory_names
from tfp_bench.board.entries import (  # noqa: F401
    DEFAULT_DIR,
    VERIFIED_FILE,
    Entry,
    LeaderboardWarning,
    SubmissionError,
    entry_path,
    entry_paths,
    load_entries,
    load_entry_files,
    md_cell,
    plain_text,
    read_bytes,
    read_results,
    submit,
    training_label,
)
from tfp_bench.board.failure_table import failure_cells, failure_counts
from tfp_bench.board.marks import load_marks, mark_text, rerun_obstacle
from tfp_bench.board.page_plots import dt_plot, gains_plot, success_plot
from tfp_bench.board.robustness import render_robustness_markdown
from tfp_bench.board.schema import privileged_of, show
from tfp_bench.core.failures import FAILURE_TAGS
from tfp_bench.core.io import write_json_atomic, write_text_atomic
from tfp_bench.harness.executor import SCHEDULES

__all__ = ["DEFAULT_DIR", "VERIFIED_FILE", "Entry", "LeaderboardWarning", "SubmissionError", "entry_path",
           "entry_paths", "load_entries", "load_entry_files", "md_cell", "privileged_of",
           "read_results", "render", "render_headline", "render_html", "render_markdown",
           "README_END", "README_START", "submit", "task_page", "update_readme",
           "training_label"]


def _iso_date(text: str) -> str:
    """The date part (YYYY-MM-DD) of a validated ISO date or date-time string."""
    try:
        return _dt.datetime.fromisoformat(text).date().isoformat()
    except (TypeError, ValueError):
        return "?"


# ------------------------------------------------------------------ rows
def _entry_row(entry: Entry, marks: dict[str, dict[str, Any]], root: Path) -> dict[str, Any]:
    """The table row of a valid entry."""
    key = entry.path.resolve().relative_to(Path(root).resolve()).as_posix()
    doc, s, code = entry.doc, entry.doc["summary"], entry.doc["code"]
    return {
        "agent": doc["agent"]["name"], "privileged": privileged_of(doc),
        "rate": 100 * s["success_rate"], "low": 100 * s["wilson95"][0], "high": 100 * s["wilson95"][1],
        "episodes": s["episodes"], "executor": doc["executor"]["schedule"],
        "training": training_label(doc["agent"]["config"]), "date": _iso_date(doc["created"]),
        "commit": (code["git_commit"] or "?")[:8], "dirty": code["git_dirty"] is True,
        "verified": mark_text(marks.get(key)), "obstacle": rerun_obstacle(doc), "reported": False}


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
    marks, refused = load_marks(root)
    for key, why in refused.items():
        warnings.warn(f"verified mark of {key!r} refused: {why}", LeaderboardWarning, stacklevel=2)
    for entry in load_entry_files(root):
        out.setdefault(entry.doc["track"], {}).setdefault(entry.doc["env"]["id"], []).append(
            _entry_row(entry, marks, root))
    for r in _reported_rows(root):
        out.setdefault(r.pop("track"), {}).setdefault(r.pop("env_id"), []).append(r)
    for envs in out.values():
        for rows in envs.values():
            rows.sort(key=lambda r: (r["reported"], r.get("obstacle") is not None, _SCHEDULE_ORDER.get(r["executor"], len(_SCHEDULE_ORDER)),
                                     -r["rate"]))
    return out


# ------------------------------------------------------------------ rendering
def _fmt(v: Any) -> str:
    return f"{v:.1f}" if isinstance(v, (int, float)) and not isinstance(v, bool) else "-"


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
             "*verified* names the date and commit of the last `tfp-bench verify` whose checks passed, "
             "with its evidence in `verification/`: *replay k/n*, k of the entry's seeds re-run with every "
             "per-episode field the same; *fresh s/m*, s successes on m seeds drawn at verification time "
             "(published nowhere before), a rate Fisher's exact test does not tell from the entry's "
             "(*retrained*: with a checkpoint trained again, not the recorded file). "
             "Entries under *cannot be re-run here* can never be verified.", ""]
    for track, envs in sorted(_rows(root).items()):
        for env_id, rows in sorted(envs.items()):
            lines += [f"## {md_cell(env_id)} — {md_cell(track)} track", "",
                      "| agent | success % | 95% CI | episodes | executor | training | date | commit | verified |",
                      "|---|---|---|---|---|---|---|---|---|"]
            lines += [_md_row(r) for r in rows if r.get("obstacle") is None]
            apart = [r for r in rows if r.get("obstacle") is not None]
            if apart:
                lines += ["", "*Cannot be re-run here (not verifiable):*", "",
                          "| agent | success % | 95% CI | episodes | executor | training | date | commit | why |",
                          "|---|---|---|---|---|---|---|---|---|"]
                lines += [_md_row({**r, "verified": r["obstacle"]}) for r in apart]
            lines.append("")

    return "\n".join(lines + render_failures_markdown(root) + render_robustness_markdown(root))


def render_failures_markdown(root: Path = DEFAULT_DIR) -> list[str]:
    """The failure-tag section: per env and track, each entry's failed episodes by tag
    (``tfp_bench.board.failure_table``), for the entries that have failed episodes."""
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
        text = plain_text(r["agent"]) + " (reported)"
    else:
        text = plain_text(r["agent"]) + (" (privileged reference)" if r["privileged"] else "")
        text += f" [{plain_text(r['training'])}]" if r["training"] != "-" else ""
        text += " [dirty]" if r["dirty"] else ""
        text += f" [{plain_text(r['verified'])}]" if r["verified"] else ""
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
    """index.html: the plots of ``tfp_bench.board.page_plots`` (matplotlib, inline SVG), one success
    plot per env and track, the executor's intervals, the committed gain analyses."""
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
            parts.append(f"<h2>{html.escape(plain_text(env_id))} &mdash; {html.escape(plain_text(track))} track</h2>")
            labelled = [{**r, "label": _plot_label(r)} for r in rows]
            title = f"{plain_text(env_id)} ({plain_text(track)})".replace("$", r"\$")
            parts.append(_figure(n, "success", success_plot(labelled, title),
                                 f"{len(rows)} rows: " + ", ".join(plain_text(r["agent"]) for r in rows)))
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


# ------------------------------------------------------------------ the front page's table
README_START = "<!-- results:start (generated by tfp-bench leaderboard; do not edit) -->"
README_END = "<!-- results:end -->"


def task_page(env_id: str) -> str:
    """The task's results page, relative to the leaderboard folder: ``tasks/<Name-vN>.md``
    (the four LIBERO suites share ``tasks/LIBERO.md``)."""
    name = env_id.split("/", 1)[-1]
    return "tasks/LIBERO.md" if name.startswith("LIBERO-") else f"tasks/{name}.md"


def _cell(r: dict[str, Any] | None, with_agent: bool = False) -> str:
    """``rate [low, high]`` of a row (``-`` for none), optionally after its agent's name."""
    if r is None:
        return "-"
    text = f"{_fmt(r['rate'])} [{_fmt(r['low'])}, {_fmt(r['high'])}]"
    return f"{md_cell(r['agent'])} {text}" if with_agent else text


def render_headline(root: Path = DEFAULT_DIR, link_prefix: str | None = None) -> str:
    """The front page's results table: per task and track with measured entries under the
    protocol's ``adaptive`` schedule (the state track first), the best learned memory agent
    (a name of ``tfp_bench.agents.memory.memory_names()`` other than ``reactive``), the
    ``reactive`` agent trained on the same recipe (else its best entry) and the privileged
    ``oracle``: success % with the Wilson 95% interval. The task links to its page
    (``task_page``, as ``link_prefix`` + page; the default prefix is the folder's name + ``/``)."""
    memories = set(memory_names()) - {"reactive"}
    prefix = f"{root.name}/" if link_prefix is None else link_prefix
    lines = ["| task | track | best memory agent, success % [95% CI] | reactive | oracle | training (memory row) |",
             "|---|---|---|---|---|---|"]
    for track, envs in sorted(_rows(root).items(), key=lambda kv: (kv[0] != "state", kv[0])):
        for env_id, rows in sorted(envs.items()):
            rows = [r for r in rows if not r["reported"] and r["executor"] == "adaptive"]
            if not rows:
                continue
            best = max((r for r in rows if r["agent"] in memories and not r["privileged"]),
                       key=lambda r: r["rate"], default=None)
            reactive = [r for r in rows if r["agent"] == "reactive"]
            same = [r for r in reactive if best is not None and r["training"] == best["training"]]
            react = max(same or reactive, key=lambda r: r["rate"], default=None)
            oracle = max((r for r in rows if r["agent"] == "oracle"), key=lambda r: r["rate"], default=None)
            page = task_page(env_id)
            task = f"`{md_cell(env_id)}`"
            task = f"[{task}]({prefix}{page})" if (root / page).exists() else task
            lines.append(f"| {task} | {md_cell(track)} | {_cell(best, with_agent=True)} | {_cell(react)} | "
                         f"{_cell(oracle)} | {md_cell(best['training']) if best else '-'} |")
    return "\n".join(lines)


def update_readme(readme: Path, root: Path = DEFAULT_DIR) -> bool:
    """Rewrite the block between ``README_START`` and ``README_END`` of ``readme`` with
    ``render_headline(root)`` (links relative to the README); nothing else changes.
    False (the file untouched) when it is missing or lacks either marker."""
    if not readme.is_file():
        return False
    text = readme.read_text(encoding="utf-8")
    start, end = text.find(README_START), text.find(README_END)
    if start < 0 or end < start:
        return False
    try:
        prefix = root.resolve().relative_to(readme.parent.resolve()).as_posix() + "/"
    except ValueError:
        prefix = root.resolve().as_posix() + "/"
    block = README_START + "\n" + render_headline(root, link_prefix=prefix) + "\n"
    new = text[:start] + block + text[end:]
    if new != text:
        write_text_atomic(readme, new)
    return True


def render(root: Path = DEFAULT_DIR) -> tuple[Path, Path]:
    """Write LEADERBOARD.md and index.html, and the results block of a ``README.md`` with
    the markers beside the folder (``update_readme``); return the two paths."""
    md_path = write_text_atomic(root / "LEADERBOARD.md", render_markdown(root) + "\n")
    html_path = write_text_atomic(root / "index.html", render_html(root) + "\n")
    update_readme(root.parent / "README.md", root)
    return md_path, html_path
