"""The layout dimension's distractor objects on LIBERO: the task's BDDL problem rebuilt
with objects from LIBERO's own set, the stored init state kept for the task's objects,
the distractors set clear of everything, and the clean scene back on the next reset
(with its own pictures: two scenes built in one process each draw with their own GL
context)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import tfp_bench  # noqa: F401  (registers the ids)
from tfp_bench.envs.libero import distractors
from tfp_bench.envs.libero.geometry import body_aabb
from tfp_bench.envs.libero.suites import libero_modules, suite_tasks
from tfp_bench.envs.perturbation import LAYOUT_KINDS, Perturbation, draw
from tfp_bench.core.seeds import TEST_SEED_START

pytestmark = pytest.mark.libero

SPATIAL, OBJECT = "TFP/LIBERO-Spatial-v0", "TFP/LIBERO-Object-v0"


def _seed_of(kind: str, level: int, start: int = TEST_SEED_START) -> int:
    """The first test seed from ``start`` whose layout draw at ``level`` is ``kind``."""
    p = Perturbation("layout", level)
    return next(s for s in range(start, start + 100) if draw(p, p.rng(s), layout_kinds=LAYOUT_KINDS)["kind"] == kind)


def test_the_rebuilt_problem_parses_with_the_distractors_on_the_task_workspace(tmp_path):
    task = suite_tasks("object")[0]
    classes = distractors.choose_classes(task.problem(), 3, np.random.default_rng(0))
    assert len(set(classes)) == 3 and not set(classes) & set(task.problem()["objects"])
    path = distractors.write_problem(task.bddl_file, task.problem(), classes, str(tmp_path))
    parsed = libero_modules().parse_problem(path)
    names = distractors.distractor_names(classes)
    assert [parsed["objects"][c] for c in classes] == [[n] for n in names]
    for c, n in task.problem()["objects"].items():   # the task's own objects unchanged
        assert parsed["objects"][c] == n
    region = f"floor_{distractors.PREFIX}_region"
    assert parsed["regions"][region]["target"] == "floor"
    assert [s for s in parsed["initial_state"] if s[1] in names] == [["on", n, region] for n in names]
    assert parsed["goal_state"] == task.problem()["goal_state"]
    # a task leaves only so many categories
    with pytest.raises(ValueError, match="distractor categories"):
        distractors.choose_classes(task.problem(), len(distractors.DISTRACTOR_POOL), np.random.default_rng(0))


def test_distractors_join_the_stored_scene_without_moving_it_and_a_clean_reset_removes_them():
    level = 4
    seed = _seed_of("distractors", level)
    env = gym.make(SPATIAL, task_id=0, obs_mode="state+rgb", image_size=(48, 48))
    clean, _ = env.reset(seed=seed)
    obs, info = env.reset(seed=seed, options={"perturbation": f"layout:{level}"})
    p = info["perturbation"]
    assert (p["kind"], p["magnitude"], len(p["objects"]), len(p["positions"])) == ("distractors", level, level, level)
    assert not set(p["objects"]) & set(suite_tasks("spatial")[0].problem()["objects"])
    # the stored init state holds for the task's objects; the arm, the instruction the same
    assert np.allclose(obs["objects"], clean["objects"], atol=1e-5)
    assert np.array_equal(obs["proprio"], clean["proprio"]) and obs["instruction"] == clean["instruction"]
    assert not np.array_equal(obs["front_rgb"], clean["front_rgb"])
    e = env.unwrapped.sim_env
    names = distractors.distractor_names(tuple(p["objects"]))
    task_boxes = [body_aabb(e, n) for n in env.unwrapped.task.movable()]
    for i, name in enumerate(names):   # set where recorded, at rest on the table, clear of the task's objects
        pos = e.sim.data.body_xpos[e.obj_body_id[name]]
        assert np.allclose(pos[:2], p["positions"][i], atol=5e-3) and pos[2] > 0.85
        lo, hi = body_aabb(e, name)
        assert not any(bool((lo < bh).all() and (hi > bl).all()) for bl, bh in task_boxes), name
    assert max(env.unwrapped._speeds().values()) < 0.02
    again, info2 = env.reset(seed=seed, options={"perturbation": f"layout:{level}"})
    assert info2["perturbation"] == p and np.array_equal(again["front_rgb"], obs["front_rgb"])
    # another seed of the task at this level: the same categories (the scene kept), elsewhere
    built = env.unwrapped._distracted.env
    other = _seed_of("distractors", level, start=seed + 1)
    _, info4 = env.reset(seed=other, options={"perturbation": f"layout:{level}", "init_state": 0})
    assert info4["perturbation"]["objects"] == p["objects"] and info4["perturbation"]["positions"] != p["positions"]
    assert env.unwrapped._distracted.env is built
    back, info3 = env.reset(seed=seed)
    assert "perturbation" not in info3
    for key in clean:
        assert np.array_equal(np.asarray(back[key]), np.asarray(clean[key])), key
    env.close()


def test_a_clean_episode_after_a_perturbed_one_of_another_seed_is_the_fresh_one():
    """Spatial task 0's cabinet and stove are placed afresh by LIBERO's sampler on every
    reset; a perturbed episode must not leave its fixtures' poses to the next one."""
    first, second = TEST_SEED_START + 1, TEST_SEED_START + 2
    fresh = gym.make(SPATIAL, task_id=0, obs_mode="state+rgb", image_size=(48, 48))
    want, _ = fresh.reset(seed=second)
    fresh.close()
    env = gym.make(SPATIAL, task_id=0, obs_mode="state+rgb", image_size=(48, 48))
    for dim in ("camera:2", f"layout:{2}"):
        env.reset(seed=first, options={"perturbation": dim})
        got, _ = env.reset(seed=second)
        for key in want:
            assert np.array_equal(np.asarray(got[key]), np.asarray(want[key])), (dim, key)
    env.close()
