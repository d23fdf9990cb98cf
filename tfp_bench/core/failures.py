"""The failure tags an env gives a failed episode (``info["failure_tag"]``), after the TFP
paper's real-robot failure analysis: Stage = wrong phase or forgotten progress, Repeat = a
completed subtask repeated, Target = wrong object or placement, Exec = a low-level grasp,
placement or contact failure."""

from __future__ import annotations

FAILURE_TAGS: tuple[str, ...] = ("Stage", "Repeat", "Target", "Exec")
