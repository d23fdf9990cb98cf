"""A comparison table of results files against a baseline agent: success with its Wilson
95% interval, the Wald interval of the difference to the baseline (the paper's
statistic), the paired view where both ran the same seeds (seeds only this agent solved /
only the baseline solved, exact McNemar p), failure tags, the mean final stage (how far
episodes got; "-" for files written before records carried it), the query interval's
mean and within-episode coefficient of variation, the checkpoint's hash and its training
seed. Files may come from several executor schedules: each is compared with the baseline
run under its own schedule (and training seed, where the baseline has several).

``pooled_table`` pools the files of one agent and schedule over their training seeds
(each checkpoint evaluated on the same test seeds): the per-seed rates, the pooled rate
with its Wilson interval, the difference to the pooled baseline, and whether the two
intervals are apart."""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Any

from tfp_bench.board.failure_table import failure_counts
from tfp_bench.board.replay import load_document
from tfp_bench.board.schema import is_int
from tfp_bench.core.stats import Interval, difference_interval, mcnemar_exact, wilson_interval


def load_results(paths: list[str | Path]) -> list[dict[str, Any]]:
    """The results documents at ``paths``, each read size-capped and validated (any episode
    count, ``verify.load_document``), or ValueError naming the file and its problems."""
    return [load_document(p) for p in paths]


def _paired(doc: dict[str, Any], base: dict[str, Any]) -> str:
    """"b/c, p=..." over the seeds both ran, or "-" when their seed sets differ."""
    mine = {e["seed"]: bool(e["success"]) for e in doc["episodes"]}
    theirs = {e["seed"]: bool(e["success"]) for e in base["episodes"]}
    if set(mine) != set(theirs):
        return "-"
    b = sum(mine[k] and not theirs[k] for k in mine)
    c = sum(theirs[k] and not mine[k] for k in mine)
    return f"{b}/{c}, p={mcnemar_exact(b, c):.2g}"


def _mean_stage(doc: dict[str, Any]) -> str:
    stages = [e.get("stage") for e in doc["episodes"]]
    if not stages or any(st is None for st in stages):
        return "-"
    return f"{sum(stages) / len(stages):.2f}"


def _check_one_env(docs: list[dict[str, Any]]) -> None:
    envs = {d["env"]["id"] for d in docs}
    if len(envs) != 1:
        raise ValueError(f"results files are from different envs: {sorted(envs)}; compare one env at a time")


def comparison_table(docs: list[dict[str, Any]], baseline: str = "reactive") -> str:
    """Markdown table, one row per results file, in the order given. Each file is compared
    with the baseline's file of its schedule and, where the baseline has several (one per
    training seed), with the one of its own training seed ("-" when there is none)."""
    _check_one_env(docs)
    by_seed: dict[tuple[str, int | None], dict[str, Any]] = {}
    for d in docs:
        if d["agent"]["name"] == baseline:
            key = (d["executor"]["schedule"], training_seed(d))
            if key in by_seed:
                seed = "" if key[1] is None else f" with training seed {key[1]}"
                raise ValueError(f"several results files for the baseline {baseline!r} under schedule "
                                 f"{key[0]!r}{seed}; pass one per schedule (and training seed)")
            by_seed[key] = d
    per_schedule = Counter(schedule for schedule, _ in by_seed)
    only = {schedule: d for (schedule, _), d in by_seed.items() if per_schedule[schedule] == 1}

    def base_of(d: dict[str, Any]) -> dict[str, Any] | None:
        schedule = d["executor"]["schedule"]
        return by_seed.get((schedule, training_seed(d))) or only.get(schedule)
    lines = [f"| agent | schedule | success / n | Wilson 95% CI (%) | vs {baseline}, pp [95% CI] | "
             f"paired vs {baseline} | failure tags | mean final stage | dt mean (s) / CV | checkpoint sha256 | "
             f"training seed |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for d in docs:
        s, n = d["summary"]["successes"], d["summary"]["episodes"]
        w = wilson_interval(s, n).as_percent()
        base = base_of(d)
        if base is not None and d["agent"]["name"] != baseline:
            b = base["summary"]
            diff = difference_interval(s, n, b["successes"], b["episodes"]).as_percent()
            vs = f"{diff[0]:+.1f} [{diff[1]:+.1f}, {diff[2]:+.1f}]"
            paired = _paired(d, base)
        else:
            vs = paired = "-"
        tags = Counter({k: v for k, v in failure_counts(d).items() if k})  # untagged failures are not a tag
        tag_text = ", ".join(f"{k} {v}" for k, v in tags.most_common()) or "-"
        k = max(len(d["episodes"]), 1)
        dt = sum(e["dt_mean"] for e in d["episodes"]) / k
        cv = sum(e.get("dt_cv", 0.0) for e in d["episodes"]) / k
        sha = d["agent"].get("checkpoint_sha256") or "-"
        lines.append(f"| {d['agent']['name']} | {d['executor']['schedule']} | {s}/{n} | [{w[1]:.1f}, {w[2]:.1f}] | "
                     f"{vs} | {paired} | {tag_text} | {_mean_stage(d)} | {dt:.3f} / {cv:.2f} | "
                     f"{'`' + sha[:12] + '`' if sha != '-' else '-'} | "
                     f"{'-' if training_seed(d) is None else training_seed(d)} |")
    return "\n".join(lines)


def training_seed(doc: dict[str, Any]) -> int | None:
    """The training seed a results file's checkpoint was trained with (None: no training)."""
    config = doc["agent"].get("config")
    train = config.get("train") if isinstance(config, dict) else None
    seed = train.get("seed") if isinstance(train, dict) else None
    return seed if is_int(seed) else None


def _pool(docs: list[dict[str, Any]]) -> dict[tuple[str, str], list[dict[str, Any]]]:
    """(agent, schedule) -> its files sorted by training seed, groups in first-seen order;
    ValueError when two files of a group share a training seed."""
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for d in docs:
        groups.setdefault((d["agent"]["name"], d["executor"]["schedule"]), []).append(d)
    for (agent, schedule), group in groups.items():
        seeds = [training_seed(d) for d in group]
        dup = sorted({str(s) for s in seeds if seeds.count(s) > 1})
        if dup:
            raise ValueError(f"{agent!r} under {schedule!r}: several results files with training seed "
                             f"{', '.join(dup)}; pass one file per training seed")
        group.sort(key=lambda d: (training_seed(d) is None, training_seed(d) or 0))
    return groups


def _apart(w: Interval, b: Interval) -> str:
    """"above" / "below" when the two intervals do not overlap, else "overlap"."""
    if w.low > b.high:
        return "above"
    if w.high < b.low:
        return "below"
    return "overlap"


def pooled_table(docs: list[dict[str, Any]], baseline: str = "reactive") -> str:
    """Markdown table, one row per (agent, schedule) pooled over training seeds, in
    first-seen order; each row is compared with the baseline's pooled row of its schedule."""
    _check_one_env(docs)
    groups = _pool(docs)
    totals = {key: (sum(d["summary"]["successes"] for d in g), sum(d["summary"]["episodes"] for d in g))
              for key, g in groups.items()}
    lines = [f"| agent | schedule | training seeds | success per seed (%) | pooled success / n | "
             f"Wilson 95% CI (%) | vs {baseline}, pp [95% CI] | intervals vs {baseline} |",
             "|---|---|---|---|---|---|---|---|"]
    for (agent, schedule), group in groups.items():
        s, n = totals[(agent, schedule)]
        interval = wilson_interval(s, n)
        w = interval.as_percent()
        base = totals.get((baseline, schedule))
        if base is not None and agent != baseline:
            diff = difference_interval(s, n, *base).as_percent()
            vs = f"{diff[0]:+.1f} [{diff[1]:+.1f}, {diff[2]:+.1f}]"
            apart = _apart(interval, wilson_interval(*base))
        else:
            vs = apart = "-"
        seeds = ", ".join("-" if training_seed(d) is None else str(training_seed(d)) for d in group)
        rates = ", ".join(f"{100 * d['summary']['successes'] / max(d['summary']['episodes'], 1):.0f}"
                          for d in group)
        lines.append(f"| {agent} | {schedule} | {seeds} | {rates} | {s}/{n} | [{w[1]:.1f}, {w[2]:.1f}] | "
                     f"{vs} | {apart} |")
    return "\n".join(lines)
