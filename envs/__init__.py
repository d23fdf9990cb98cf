"""Simulated tasks of tfp-bench (installed as ``tfp_bench.envs``).

Importing this package registers every row of ``registry.TASKS`` with Gymnasium under
the ``TFP`` namespace. Each task lives in one file named after it, its scripted expert
beside it; ``registry.py`` is the one table that lists them.
"""

from __future__ import annotations

from . import rendering  # noqa: F401  (chooses the headless GL backend before mujoco loads)
from .registry import (SIMULATORS, TASKS, TRACKS, TaskSpec, check_obs_mode, env_ids, expert_rng, make_expert,
                       register_all, task_spec, track_env_kwargs)

register_all()

ENV_IDS: tuple[str, ...] = env_ids()
A1_ENV_IDS: tuple[str, ...] = env_ids("mujoco")  # the A1-arm tasks (MuJoCo)


def check_env_id(env_id: str) -> str:
    """``env_id`` if it is registered, else ValueError listing the valid ids."""
    return task_spec(env_id).id


__all__ = ["A1_ENV_IDS", "ENV_IDS", "SIMULATORS", "TASKS", "TRACKS", "TaskSpec", "check_env_id", "check_obs_mode",
           "env_ids", "expert_rng", "make_expert", "task_spec", "track_env_kwargs"]
