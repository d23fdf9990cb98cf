"""Write-gain event alignment (the paper's first mechanistic analysis), on memory traces
recorded with ``--record-memory`` (``tfp_bench.harness.memory_trace``).

Per rollout, the change of the write gain between queries is
``D_t = mean_i |g_t,i - g_t-1,i|`` (t >= 1; g (T, Dh) the gate of the update at query t).
An event's label is the first query after it (the one whose observation shows its
outcome); events at the same query count once. For each event e the peak is
``max D`` over queries e-W..e+W (W = 6) and its offset the lag (negative: the peak comes
before the label, it leads). The far non-event baseline is D at queries more than X = 8
from every event of the rollout. The ratio is mean(peak) / mean(baseline), with a 95%
interval from a bootstrap over rollouts (events and baseline resampled together, one
rollout at a time). Because a maximum over 2W+1 queries exceeds a typical single D
even without events, the width-matched control divides by the mean maximum over
(2W+1)-query windows that lie wholly in the baseline instead (None where a rollout is
too short to hold one).

Both baselines lie far from events, which on the A1 tasks means mostly where the arm
is idle (before the first grasp, after the task is done): they measure "busy against
idle" as much as alignment with events. The shuffled-label control asks the sharper
question. In each rollout it puts as many pseudo-events as the rollout has events at
random queries between its first and last event, and takes the same peak statistic,
``shuffles`` times. It reports the mean shuffled peak, the ratio of the real peak to it,
and the permutation p-value (the share of shuffles whose mean peak reaches the real one).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from tfp_bench.harness.memory_trace import Trace


@dataclass(frozen=True)
class GainConfig:
    """Attributes: window W (queries each side of an event), exclude X (the baseline keeps
    queries farther than X from every event), bootstrap resamples, seed of the bootstrap
    and of the shuffles, curve half-width of the aligned mean curve (queries), gate the
    trace entry read, shuffles of the shuffled-label control."""

    window: int = 6
    exclude: int = 8
    bootstrap: int = 2000
    seed: int = 0
    curve: int = 12
    gate: str = "g"
    shuffles: int = 200

    def __post_init__(self) -> None:
        for name in ("window", "exclude", "curve"):
            if getattr(self, name) < 0:
                raise ValueError(f"GainConfig.{name} must be >= 0, got {getattr(self, name)}")
        if self.bootstrap < 1:
            raise ValueError(f"GainConfig.bootstrap must be >= 1, got {self.bootstrap}")
        if self.shuffles < 1:
            raise ValueError(f"GainConfig.shuffles must be >= 1, got {self.shuffles}")


def gain_changes(g: np.ndarray) -> np.ndarray:
    """D (T,) of a gate trace g (T, Dh): D_0 = nan, D_t = mean_i |g_t,i - g_t-1,i|."""
    g = np.asarray(g, dtype=np.float64)
    if g.ndim != 2:
        raise ValueError(f"a gate trace must be (T, Dh), got shape {g.shape}")
    d = np.full(g.shape[0], np.nan)
    d[1:] = np.abs(np.diff(g, axis=0)).mean(axis=1)
    return d


def event_instants(event_queries: np.ndarray, t: int) -> np.ndarray:
    """The distinct label queries that have a D (1 <= e <= T - 1), sorted."""
    e = np.unique(np.asarray(event_queries, dtype=np.int64))
    return e[(e >= 1) & (e <= t - 1)]


@dataclass(frozen=True)
class RolloutAlignment:
    """One rollout's share: peak D and lag per event, baseline D values, width-matched
    baseline window maxima, and D around each event (offsets -curve..curve, nan off the
    rollout)."""

    peaks: np.ndarray
    lags: np.ndarray
    baseline: np.ndarray
    baseline_windows: np.ndarray
    curves: np.ndarray


def align_rollout(d: np.ndarray, events: np.ndarray, cfg: GainConfig) -> RolloutAlignment:
    """The alignment of one rollout's D (T,) on its event instants (see the module doc)."""
    t = len(d)
    idx = np.arange(t)
    far = (idx >= 1) & np.all(np.abs(idx[:, None] - events[None, :]) > cfg.exclude, axis=1) if len(events) else idx >= 1
    peaks, lags = [], []
    for e in events:
        lo, hi = max(1, e - cfg.window), min(t - 1, e + cfg.window)
        seg = d[lo:hi + 1]
        j = int(np.nanargmax(seg))
        peaks.append(seg[j])
        lags.append(lo + j - e)
    w = 2 * cfg.window + 1
    windows = [d[c - cfg.window:c + cfg.window + 1].max() for c in range(1 + cfg.window, t - cfg.window)
               if far[c - cfg.window:c + cfg.window + 1].all()] if t >= w + 1 else []
    return RolloutAlignment(np.asarray(peaks, float), np.asarray(lags, float), d[far],
                            np.asarray(windows, float), event_curves(d, events, cfg.curve))


def event_curves(d: np.ndarray, events: np.ndarray, half: int) -> np.ndarray:
    """D around each event (E, 2 half + 1), offsets -half..half, nan off the rollout."""
    t = len(d)
    offs = np.asarray(events, dtype=np.int64)[:, None] + np.arange(-half, half + 1)[None]
    return np.where((offs >= 1) & (offs < t), d[np.clip(offs, 0, t - 1)], np.nan).reshape(-1, 2 * half + 1)


def _ratio(parts: list[RolloutAlignment], key: str) -> float | None:
    peaks = np.concatenate([p.peaks for p in parts]) if parts else np.empty(0)
    base = np.concatenate([getattr(p, key) for p in parts]) if parts else np.empty(0)
    if len(peaks) == 0 or len(base) == 0 or base.mean() <= 0:
        return None
    return float(peaks.mean() / base.mean())


def _bootstrap(parts: list[RolloutAlignment], key: str, cfg: GainConfig) -> list[float] | None:
    rng = np.random.default_rng(cfg.seed)
    values = []
    for _ in range(cfg.bootstrap):
        r = _ratio([parts[i] for i in rng.integers(0, len(parts), len(parts))], key)
        if r is not None:
            values.append(r)
    if len(values) < 0.5 * cfg.bootstrap:  # most resamples have no event or no baseline
        return None
    return [float(np.percentile(values, 2.5)), float(np.percentile(values, 97.5))]


def _peak_mean(rollouts: list[tuple[np.ndarray, np.ndarray]], w: int) -> float:
    peaks = [np.nanmax(d[max(1, e - w):min(len(d) - 1, e + w) + 1]) for d, events in rollouts for e in events]
    return float(np.mean(peaks))


def shuffled_control(rollouts: list[tuple[np.ndarray, np.ndarray]], cfg: GainConfig) -> dict[str, Any]:
    """The shuffled-label control (module doc) over (D, event instants) per rollout."""
    rng = np.random.default_rng(cfg.seed + 1)
    real = _peak_mean(rollouts, cfg.window)
    spans = [(d, int(ev.min()), int(ev.max()), len(ev)) for d, ev in rollouts if len(ev)]
    means, curves = [], []
    for _ in range(cfg.shuffles):
        fake = [(d, rng.integers(lo, hi + 1, n)) for d, lo, hi, n in spans]
        means.append(_peak_mean(fake, cfg.window))
        curves += [event_curves(d, ev, cfg.curve) for d, ev in fake]  # only the curves: no full alignment
    means = np.asarray(means)
    return {"shuffled_peak_mean": float(means.mean()), "event_vs_shuffled": float(real / means.mean()),
            "shuffled_p": float((np.sum(means >= real) + 1) / (len(means) + 1)), "shuffles": cfg.shuffles,
            "curve_shuffled": _curve_mean(np.concatenate(curves))}


def analyze_gains(traces: list[Trace], cfg: GainConfig = GainConfig()) -> dict[str, Any]:
    """The event-alignment result over ``traces`` (a JSON-ready dict; see the module doc).

    Raises ValueError when the traces carry no gate (a memory without one, or a run
    evaluated without ``--record-memory``) or hold no event."""
    if not traces:
        raise ValueError("no rollouts to analyse (with successful_only, none of the episodes succeeded)")
    parts, kinds, rollouts = [], Counter(), []
    for tr in traces:
        g = tr.get(cfg.gate)
        if g is None:
            raise ValueError(f"the trace of seed {tr.seed} ({tr.meta.get('agent', '?')}) has no {cfg.gate!r} entry: "
                             "the agent's memory has no gate (the reactive agent has no memory), or the run was "
                             "evaluated without --record-memory")
        labels = tr.event_queries()
        events = event_instants(labels, tr.queries)
        kinds.update(name.split(":")[0] for name, q in zip(tr.names, labels) if 1 <= q <= tr.queries - 1)
        d = gain_changes(g)
        parts.append(align_rollout(d, events, cfg))
        rollouts.append((d, events))
    n_events = int(sum(len(p.peaks) for p in parts))
    if n_events == 0:
        raise ValueError(f"the {len(traces)} rollouts hold no event with a query after it; nothing to align on")
    lags = np.concatenate([p.lags for p in parts])
    base = np.concatenate([p.baseline for p in parts])
    curves = np.concatenate([p.curves for p in parts])
    ratio = _ratio(parts, "baseline")
    matched = _ratio(parts, "baseline_windows")
    changes = np.concatenate([d[1:] for d, _ in rollouts])  # the D of every rollout, computed once above
    constant = bool(len(changes) == 0 or changes.max() <= 1e-12)
    return {
        "config": asdict(cfg),
        "rollouts": len(traces), "successful_rollouts": int(sum(tr.success for tr in traces)),
        "events": n_events, "event_kinds": dict(sorted(kinds.items())),
        "baseline_queries": int(len(base)),
        "baseline_windows": int(sum(len(p.baseline_windows) for p in parts)),
        "peak_mean": float(np.concatenate([p.peaks for p in parts]).mean()),
        "baseline_mean": float(base.mean()) if len(base) else None,
        "ratio": ratio, "ratio_ci95": _bootstrap(parts, "baseline", cfg) if ratio is not None else None,
        "matched_ratio": matched,
        "matched_ratio_ci95": _bootstrap(parts, "baseline_windows", cfg) if matched is not None else None,
        "lag_mean": float(lags.mean()), "lag_median": float(np.median(lags)),
        "gate_constant": constant,
        **shuffled_control(rollouts, cfg),
        "curve": {"offsets": list(range(-cfg.curve, cfg.curve + 1)), "mean": _curve_mean(curves)},
    }


def _curve_mean(curves: np.ndarray) -> list[float | None]:
    """Mean D per offset over the events that reach it (None where none does)."""
    n = np.sum(~np.isnan(curves), axis=0)
    total = np.nansum(curves, axis=0)
    return [float(s / k) if k else None for s, k in zip(total, n)]
