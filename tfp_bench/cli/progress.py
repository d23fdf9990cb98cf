"""Progress display: a live bar on a terminal, plain lines in a log file.

Rich draws nothing until the end when stdout is not a terminal (``nohup``, SLURM, CI), so a
70-minute training run would be silent for 70 minutes. ``make_progress`` returns a rich
``Progress`` on a terminal and otherwise a ``LineProgress`` with the same ``add_task`` /
``update`` calls, which prints one line each time a task passes another tenth of its total.
"""

from __future__ import annotations

import time

from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn


class LineProgress:
    """A task list that prints ``description done/total elapsed status`` at each tenth.

    ``parts`` is how many lines a task prints over its whole run (the last one at completion);
    a task that starts part-way (a resumed evaluation) prints from its next boundary on.
    """

    def __init__(self, console: Console, parts: int = 10) -> None:
        if parts < 1:
            raise ValueError(f"parts must be a positive int, got {parts!r}")
        self._console, self._parts = console, parts
        self._tasks: list[dict] = []

    def __enter__(self) -> "LineProgress":
        return self

    def __exit__(self, *exc) -> None:
        return None

    def add_task(self, description: str, total: int, completed: int = 0, status: str = "") -> int:
        if total < 1:
            raise ValueError(f"a task's total must be a positive int, got {total!r}")
        self._tasks.append({"description": description, "total": total, "completed": completed,
                            "status": status, "start": time.monotonic(),
                            "printed": self._part(completed, total)})
        return len(self._tasks) - 1

    def update(self, task: int, advance: int = 0, completed: int | None = None, status: str | None = None) -> None:
        t = self._tasks[task]
        t["completed"] = (completed if completed is not None else t["completed"]) + advance
        if status is not None:
            t["status"] = status
        part = self._part(t["completed"], t["total"])
        if part > t["printed"]:
            t["printed"] = part
            secs = int(time.monotonic() - t["start"])
            self._console.print(f"{escape(t['description'])} {t['completed']}/{t['total']} "
                                f"{secs // 3600}:{secs // 60 % 60:02d}:{secs % 60:02d} {escape(t['status'])}",
                                highlight=False)

    def _part(self, done: int, total: int) -> int:
        """Index of the last tenth (of ``parts``) that ``done`` has reached."""
        return min(done, total) * self._parts // total


def make_progress(console: Console) -> Progress | LineProgress:
    """A live bar when ``console`` writes to a terminal, else plain lines."""
    if console.is_terminal:
        return Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                        TimeElapsedColumn(), TextColumn("{task.fields[status]}"), console=console)
    return LineProgress(console)
