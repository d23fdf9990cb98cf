"""The executor's schedule names (their rules are in ``tfp_bench.harness.executor``).

Example:
    >>> demo_schedules("adaptive"), demo_schedules("mixed")
    (('adaptive',), ('full', 'adaptive', 'random', 'jitter'))
"""

from __future__ import annotations

SCHEDULES: tuple[str, ...] = ("full", "adaptive", "random", "jitter")
#: schedules demonstrations can be collected under: one of ``SCHEDULES``, or ``mixed``
#: (episode i of a collection runs under ``SCHEDULES[i % 4]``, so the demos cover every
#: interval pattern the evaluation schedules produce)
DEMO_SCHEDULES: tuple[str, ...] = (*SCHEDULES, "mixed")


def demo_schedules(schedule: str) -> tuple[str, ...]:
    """The schedules a collection under ``schedule`` cycles through, episode by episode."""
    if schedule not in DEMO_SCHEDULES:
        raise ValueError(f"unknown demo schedule {schedule!r}; valid: {', '.join(DEMO_SCHEDULES)}")
    return SCHEDULES if schedule == "mixed" else (schedule,)
