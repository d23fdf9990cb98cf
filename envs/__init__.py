"""Simulated tasks of tfp-bench (installed as ``tfp_bench.envs``).

Importing this package registers the environments with Gymnasium under the ``TFP``
namespace. Each task lives in one file named after it, its scripted expert beside it.
"""

from __future__ import annotations

from . import rendering  # noqa: F401  (chooses the headless GL backend before mujoco loads)

import gymnasium as gym
import numpy as np

A1_ENV_IDS: tuple[str, ...] = ("TFP/ObjectSwap-v0", "TFP/CountingPickPlace-v0")   # MuJoCo, A1 arm
MANISKILL_ENV_IDS: tuple[str, ...] = ("TFP/ShellGameTouch-v0",)                     # ManiSkill3, Panda
ENV_IDS: tuple[str, ...] = A1_ENV_IDS + MANISKILL_ENV_IDS
MAX_EPISODE_STEPS: dict[str, int] = {"TFP/ObjectSwap-v0": 450, "TFP/CountingPickPlace-v0": 450,
                                     "TFP/ShellGameTouch-v0": 90}
_ENTRY_POINTS = {
    "TFP/ObjectSwap-v0": "tfp_bench.envs.object_swap:ObjectSwapEnv",
    "TFP/CountingPickPlace-v0": "tfp_bench.envs.counting_pick_place:CountingPickPlaceEnv",
    "TFP/ShellGameTouch-v0": "tfp_bench.envs.shell_game.env:ShellGameTouchEnv",  # needs the [maniskill] extra
}
# What an action means: ``joint_position`` (absolute joint targets + gripper; learned
# agents predict them relative to the current joints) or ``delta`` (already relative).
ACTION_KIND: dict[str, str] = {"TFP/ObjectSwap-v0": "joint_position", "TFP/CountingPickPlace-v0": "joint_position",
                               "TFP/ShellGameTouch-v0": "delta"}

for _env_id in ENV_IDS:
    if _env_id not in gym.registry:
        gym.register(id=_env_id, entry_point=_ENTRY_POINTS[_env_id],
                     max_episode_steps=MAX_EPISODE_STEPS[_env_id])


def check_env_id(env_id: str) -> str:
    """``env_id`` if it is one of ours, else ValueError listing the valid ids."""
    if env_id not in ENV_IDS:
        raise ValueError(f"unknown env id {env_id!r}; valid ids: {', '.join(ENV_IDS)}")
    return env_id


EXPERT_STREAM = 7  # keeps an expert's random stream apart from the env's


def expert_rng(seed: int) -> np.random.Generator:
    """The expert's generator for an episode seed (independent of the env's stream)."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), EXPERT_STREAM]))


def make_expert(env_id: str, rng: np.random.Generator):
    """The scripted expert of a task (see ``envs/a1/expert.py`` for the signature)."""
    check_env_id(env_id)
    if env_id == "TFP/ObjectSwap-v0":
        from .object_swap_expert import ObjectSwapExpert
        return ObjectSwapExpert(rng)
    if env_id == "TFP/ShellGameTouch-v0":
        from .shell_game.expert import ShellGameExpert
        return ShellGameExpert(rng)
    from .counting_pick_place_expert import CountingPickPlaceExpert
    return CountingPickPlaceExpert(rng)
