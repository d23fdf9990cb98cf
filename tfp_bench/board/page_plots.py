"""The leaderboard page's plots, drawn with matplotlib and inlined as SVG (so index.html
stays one self-contained file): success with Wilson intervals per env, track and
schedule; the executor's intervals per schedule; the write-gain alignment of the
committed analyses. The SVG is reproducible (fixed id salt, no date), so rendering the
same entries twice gives the same page."""

from __future__ import annotations

import io
import math
from typing import Any

SCHEDULE_COLOURS = {"adaptive": "#3a7bd5", "full": "#5aa469", "random": "#d9822b", "jitter": "#8e6bbf"}
REPORTED_COLOUR = "#b0b0b0"


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams.update({"svg.hashsalt": "tfp-bench", "svg.fonttype": "none", "font.size": 8})
    return plt


def svg_of(fig) -> str:
    """The figure as an inline ``<svg>`` element (no XML prologue, no date)."""
    plt = _pyplot()
    buf = io.StringIO()
    fig.savefig(buf, format="svg", metadata={"Date": None, "Creator": None}, bbox_inches="tight")
    plt.close(fig)
    text = buf.getvalue()
    return text[text.index("<svg"):]


def success_plot(rows: list[dict[str, Any]], title: str) -> str:
    """Horizontal bars of success (%) with Wilson 95% error bars, one per leaderboard row
    (its ``label``, ``rate``, ``low``, ``high``, ``executor``, ``reported``; measured rows
    coloured by executor schedule, the paper's reported rows grey)."""
    plt = _pyplot()
    n = len(rows)
    fig, ax = plt.subplots(figsize=(6.4, 0.8 + 0.24 * n))
    ys = list(range(n))[::-1]
    for y, r in zip(ys, rows):
        colour = REPORTED_COLOUR if r["reported"] else SCHEDULE_COLOURS.get(r["executor"], "#555555")
        ax.barh(y, r["rate"], color=colour, height=0.7)
        if isinstance(r.get("low"), (int, float)) and isinstance(r.get("high"), (int, float)):
            ax.errorbar(r["rate"], y, xerr=[[r["rate"] - r["low"]], [r["high"] - r["rate"]]], fmt="none",
                        ecolor="black", elinewidth=0.8, capsize=2)
    ax.set_yticks(ys, [r["label"] for r in rows])
    ax.set_xlim(0, 100)
    ax.set_xlabel("success (%) with Wilson 95% interval")
    ax.set_title(title)
    handles = [plt.Rectangle((0, 0), 1, 1, color=c) for s, c in SCHEDULE_COLOURS.items()
               if any(r["executor"] == s and not r["reported"] for r in rows)]
    names = [s for s in SCHEDULE_COLOURS if any(r["executor"] == s and not r["reported"] for r in rows)]
    if any(r["reported"] for r in rows):
        handles.append(plt.Rectangle((0, 0), 1, 1, color=REPORTED_COLOUR))
        names.append("reported in the paper")
    if handles:
        ax.legend(handles, names, fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    return svg_of(fig)


def dt_plot(dt_by_schedule: dict[str, list[float]]) -> str:
    """Histograms of the per-episode mean interval dt (s) between queries, one per
    executor schedule, over every measured episode of the leaderboard."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 2.8))
    values = [v for vs in dt_by_schedule.values() for v in vs]
    lo, hi = min(values), max(values)
    bins = [lo + (hi - lo) * i / 40 for i in range(41)] if hi > lo else 10
    for schedule, vs in sorted(dt_by_schedule.items()):
        ax.hist(vs, bins=bins, histtype="step", linewidth=1.4, color=SCHEDULE_COLOURS.get(schedule, "#555555"),
                label=f"{schedule} ({len(vs)} episodes)", density=True)
    ax.set_xlabel("mean dt between queries in an episode (s)")
    ax.set_ylabel("density")
    ax.set_title("executor intervals per schedule")
    ax.legend(fontsize=7)
    fig.tight_layout()
    return svg_of(fig)


def gains_plot(results: list[dict[str, Any]]) -> str:
    """The committed write-gain analyses: mean D_t aligned on events, one line per result,
    each divided by the mean D around its shuffled labels (so 1 is a typical busy query;
    ``tfp_bench.analysis.gains``)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 3.2))
    for i, res in enumerate(results):
        shuffled = [v for v in res.get("curve_shuffled") or [] if v is not None]
        base = sum(shuffled) / len(shuffled) if shuffled else None
        if not base:
            continue
        offs = res["curve"]["offsets"]
        ys = [math.nan if v is None else v / base for v in res["curve"]["mean"]]
        ax.plot(offs, ys, marker="o", ms=2.5, lw=1.2, color=f"C{i % 10}",
                label=f"{str(res.get('label', '?')).replace('$', chr(92) + '$')}: {res['event_vs_shuffled']:.2f}x (p {res['shuffled_p']:.2f}), "
                      f"{res['events']} events")
    ax.axhline(1.0, color="0.3", ls="--", lw=0.8)
    ax.axvline(0, color="0.5", lw=0.8)
    ax.set_xlabel("queries from the event label")
    ax.set_ylabel("D_t / mean D at shuffled labels")
    ax.set_title("write-gain change aligned on events")
    ax.legend(fontsize=6.5)
    fig.tight_layout()
    return svg_of(fig)
