"""Every perturbation level stays solvable: the scripted expert, which reads the privileged
state, succeeds at levels 1-5 of every dimension a task takes.

Two kinds of dimension. ``robot`` and ``layout`` move the physics (the start joints; the
objects and fixtures): the expert is rolled out at every level on held-out seeds and must
succeed in at least 95% of them. The others change only what is seen or said (the camera,
lights, colours, image noise, the instruction): the physics under their strongest level
must be the clean episode's, step for step, so the expert's clean success carries over
(``tests/test_experts.py``). The A1 tasks are checked at v1 (the committed perturbed
entries) and v2, and OccludedIntercept; the v0 tasks share v1's scenes in joint mode.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from tfp_bench.envs import expert_rng, make_expert, task_spec
from tfp_bench.envs.perturbation import DIMENSIONS, LEVELS

pytestmark = pytest.mark.mujoco

TASKS = ("TFP/ObjectSwap-v1", "TFP/ObjectSwap-v2", "TFP/CountingPickPlace-v1", "TFP/CountingPickPlace-v2",
         "TFP/OccludedIntercept-v0")
PHYSICAL = ("robot", "layout")
#: held-out seeds, four per level: 20 episodes per dimension, at most one may fail
LEVEL_SEEDS = range(6100, 6104)
SUCCESS_BOUND = 0.95


def _offered(env_id: str, dims) -> list[str]:
    return [d for d in dims if d in task_spec(env_id).env_class().perturbation_dims()]


def _expert_episode(env_id: str, seed: int, perturbation: str | None, steps: int | None = None):
    env = gym.make(env_id, perturbation=perturbation)
    _, first = env.reset(seed=seed)
    expert = make_expert(env_id, expert_rng(seed))
    expert.reset(env)
    qpos = []
    for _ in range(steps or 10**6):
        _, _, term, trunc, info = env.step(expert.act(env))
        qpos.append(env.unwrapped.data.qpos.copy())
        if term or trunc:
            break
    env.close()
    return first, info, np.array(qpos)


@pytest.mark.slow
@pytest.mark.parametrize("env_id,dim", [(e, d) for e in TASKS for d in _offered(e, PHYSICAL)])
def test_the_expert_solves_every_level_of_the_dimensions_that_move_the_physics(env_id, dim):
    per_level = {}
    for level in LEVELS:
        runs = [_expert_episode(env_id, s, f"{dim}:{level}")[1] for s in LEVEL_SEEDS]
        per_level[level] = [(r["success"], r["failure_tag"]) for r in runs]
    successes = sum(ok for runs in per_level.values() for ok, _ in runs)
    total = sum(len(runs) for runs in per_level.values())
    assert successes >= SUCCESS_BOUND * total, per_level


@pytest.mark.parametrize("env_id,dim", [(e, d) for e in TASKS for d in _offered(e, DIMENSIONS)
                                         if d not in PHYSICAL])
def test_dimensions_that_change_what_is_seen_or_said_leave_the_physics_alone(env_id, dim):
    _, _, clean = _expert_episode(env_id, 6100, None, steps=60)
    info, _, perturbed = _expert_episode(env_id, 6100, f"{dim}:{max(LEVELS)}", steps=60)
    assert info["perturbation"]["dim"] == dim
    np.testing.assert_array_equal(perturbed, clean)
