"""Progress lines for logs: one per tenth of a task, a live bar only on a terminal."""

from __future__ import annotations

import io

import pytest
from rich.console import Console
from rich.progress import Progress

from tfp_bench.cli.progress import LineProgress, make_progress


def _console() -> tuple[Console, io.StringIO]:
    buf = io.StringIO()
    return Console(file=buf, width=200), buf


def test_a_line_per_tenth_and_one_at_the_end():
    console, buf = _console()
    with LineProgress(console) as prog:
        task = prog.add_task("train tfp", total=40, status="")
        for step in range(1, 41):
            prog.update(task, completed=step, status=f"loss {1 / step:.3f}")
    lines = buf.getvalue().splitlines()
    assert [ln.split()[2] for ln in lines] == [f"{4 * i}/40" for i in range(1, 11)]
    assert lines[-1].startswith("train tfp 40/40 ") and lines[-1].endswith("loss 0.025")


def test_advance_and_a_resumed_task_print_from_the_next_tenth():
    console, buf = _console()
    prog = LineProgress(console, parts=4)
    task = prog.add_task("eval", total=8, completed=5, status="resumed 5")
    for _ in range(3):
        prog.update(task, advance=1)
    assert [ln.split()[1] for ln in buf.getvalue().splitlines()] == ["6/8", "8/8"]


def test_a_small_task_prints_every_step_and_markup_is_not_interpreted():
    console, buf = _console()
    prog = LineProgress(console)
    task = prog.add_task("collect [red]x", total=3)
    for _ in range(3):
        prog.update(task, advance=1, status="[bold]ok")
    assert buf.getvalue().splitlines()[0].startswith("collect [red]x 1/3 ")
    assert buf.getvalue().splitlines()[0].endswith("[bold]ok")
    assert len(buf.getvalue().splitlines()) == 3


def test_bad_totals_are_clear_errors():
    console, _ = _console()
    with pytest.raises(ValueError, match="total must be a positive int, got 0"):
        LineProgress(console).add_task("x", total=0)
    with pytest.raises(ValueError, match="parts must be a positive int, got 0"):
        LineProgress(console, parts=0)


def test_bar_on_a_terminal_lines_elsewhere():
    assert isinstance(make_progress(Console(file=io.StringIO())), LineProgress)
    assert isinstance(make_progress(Console(file=io.StringIO(), force_terminal=True)), Progress)
