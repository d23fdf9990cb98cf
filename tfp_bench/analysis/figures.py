"""Figures of the analyses and the leaderboard, drawn with matplotlib (Agg backend, no
display): the write-gain change aligned on events, and the intervention's distance
matrix. Each function writes one PNG and returns its path."""

from __future__ import annotations

from pathlib import Path
from typing import Any


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(plt, fig, path: str | Path) -> Path:
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def gain_figure(result: dict[str, Any], path: str | Path, title: str = "") -> Path:
    """Mean D_t aligned on events (offset 0 = the event's label query), the far
    non-event baseline as a dashed line, the +-W peak window shaded."""
    plt = _pyplot()
    offs = result["curve"]["offsets"]
    mean = [float("nan") if v is None else v for v in result["curve"]["mean"]]
    w = result["config"]["window"]
    fig, ax = plt.subplots(figsize=(5.0, 3.0), dpi=120)
    ax.axvspan(-w, w, color="0.92", label=f"peak window (+-{w})")
    ax.plot(offs, mean, marker="o", ms=3, color="C0", label="mean D around events")
    if result.get("curve_shuffled"):
        ax.plot(offs, [float("nan") if v is None else v for v in result["curve_shuffled"]], color="0.5", ls=":",
                label="around shuffled labels")
    if result.get("baseline_mean") is not None:
        ax.axhline(result["baseline_mean"], color="C3", ls="--", label="far non-event baseline")
    ax.axvline(0, color="0.4", lw=0.8)
    ax.set_xlabel("queries from the event label")
    ax.set_ylabel("D = mean |g_t - g_t-1|")
    ratio, shuffled = result.get("ratio"), result.get("event_vs_shuffled")
    sub = ([f"{ratio:.1f}x the far baseline"] if ratio is not None else []) + (
        [f"{shuffled:.2f}x shuffled labels (p = {result['shuffled_p']:.2f})"] if shuffled is not None else [])
    ax.set_title(title + ("\n" + ", ".join(sub) if sub else ""), fontsize=8)
    ax.legend(fontsize=6.5, loc="lower left")
    return _save(plt, fig, path)


def intervention_figure(result: dict[str, Any], path: str | Path, title: str = "") -> Path:
    """The L x L matrix of chunk distances between beliefs (same observation, same noise)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(4.2, 3.6), dpi=120)
    im = ax.imshow(result["matrix"], cmap="viridis")
    start = result["start"]
    n = len(result["matrix"])
    ticks = list(range(0, n, max(1, n // 5)))
    ax.set_xticks(ticks, [str(start + t) for t in ticks])
    ax.set_yticks(ticks, [str(start + t) for t in ticks])
    ax.set_xlabel("belief of query")
    ax.set_ylabel("belief of query")
    ax.set_title(title + f"\n(the observation of query {result['fixed']})", fontsize=8)
    fig.colorbar(im, ax=ax, label="per-step L2 distance of chunks")
    return _save(plt, fig, path)
