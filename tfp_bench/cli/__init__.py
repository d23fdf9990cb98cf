"""The ``tfp-bench`` command line: list, describe, doctor, collect, train, eval, run, serve,
sweep, submit, leaderboard, compare, verify, analyze (gains, intervention). Defaults come from the config dataclasses (``ExecutorConfig``,
``TrainConfig``, ``EvalConfig``); outputs go under the working directory or ``--outputs``
(``tfp_bench/pipeline/outputs.py``).

One module per group of commands: ``run`` (collect, train, eval, run, serve), ``board`` (submit,
leaderboard, compare, verify, sweep), ``info`` (list, describe, doctor), ``analyze`` (gains, intervention); ``common`` holds what
they share.
"""

from __future__ import annotations

from . import analyze, board, info, run  # noqa: F401, I001  (each registers its commands, in this order)
from .common import app, console

__all__ = ["app", "console"]

if __name__ == "__main__":
    app()
