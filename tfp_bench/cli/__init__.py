"""The ``tfp-bench`` command line: list, describe, collect, train, eval, run, compare, submit,
leaderboard, verify, doctor, analyze. Defaults come from the config dataclasses (``ExecutorConfig``,
``TrainConfig``, ``EvalConfig``); outputs go under the working directory or ``--outputs``
(``tfp_bench/outputs.py``).

One module per group of commands: ``run`` (collect, train, eval, run), ``board`` (submit,
leaderboard, compare, verify), ``info`` (list, describe, doctor), ``analyze`` (gains, intervention); ``common`` holds what
they share.
"""

from __future__ import annotations

from . import run, board, info, analyze  # noqa: F401, I001  (each registers its commands, in this order)
from .common import app, console
from .run import _set_aside

__all__ = ["app", "console", "_set_aside"]

if __name__ == "__main__":
    app()
