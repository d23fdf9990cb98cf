"""Failure tags as a table like the paper's real-robot one (its "failure analysis"): per
agent the successes and, over the failed episodes, how many carry each of the env's tags
(``tfp_bench.core.failures``). Where the paper marks the dominant tag with a check mark
and occasional ones with a circle, this table gives the counts and their share of the
failures, the dominant tag in bold."""

from __future__ import annotations

from collections import Counter
from typing import Any

from tfp_bench.core.failures import FAILURE_TAGS


def failure_counts(doc: dict[str, Any]) -> Counter:
    """Tag -> failed episodes of a results document carrying it (untagged failures under
    ``None``)."""
    return Counter(e.get("failure_tag") for e in doc["episodes"] if not e["success"])


def failure_cells(doc: dict[str, Any]) -> list[str]:
    """The four tag cells of a results document's row: ``n (p%)``, the most frequent in
    bold, ``-`` for none."""
    counts = failure_counts(doc)
    failed = sum(counts.values())
    top = max((counts[t] for t in FAILURE_TAGS), default=0)
    cells = []
    for tag in FAILURE_TAGS:
        n = counts[tag]
        text = "-" if n == 0 else f"{n} ({100 * n / failed:.0f}%)"
        cells.append(f"**{text}**" if n and n == top else text)
    return cells


def failure_table(docs: list[dict[str, Any]]) -> str:
    """A markdown table, one row per results document (env, agent, schedule, success,
    the four tags, untagged failures)."""
    lines = ["| env | agent | schedule | success / n | " + " | ".join(FAILURE_TAGS) + " | untagged |",
             "|---|---|---|---|" + "---|" * (len(FAILURE_TAGS) + 1)]
    for d in docs:
        s = d["summary"]
        untagged = failure_counts(d)[None]
        lines.append(f"| {d['env']['id']} | {d['agent']['name']} | {d['executor']['schedule']} | "
                     f"{s['successes']}/{s['episodes']} | " + " | ".join(failure_cells(d)) + f" | {untagged or '-'} |")
    return "\n".join(lines)
