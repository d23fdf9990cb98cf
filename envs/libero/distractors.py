"""Distractor objects for the layout dimension on LIBERO: the task's BDDL problem with
extra objects from LIBERO's own object set, and where they go in an episode.

LIBERO-plus adds 1-5 objects from a set of 868 new ones that only its authors' hub
serves; here they come from the objects LIBERO ships (``DISTRACTOR_POOL``: its grocery
items and mugs), never a category the task already has, one set of categories per task
and count (``category_rng``). The scene is rebuilt with them (LIBERO builds a scene from
its BDDL file); the stored init states still apply to the task's own objects (their
joints keep their order), and the distractors are then set on the workspace between the
task's objects, clear of everything, from the episode's perturbation stream.
"""

from __future__ import annotations

import os
import re
from collections import Counter
from typing import Any

import numpy as np

from tfp_bench.core.seeds import PERTURB_STREAM

from .geometry import body_aabb, free_joint

#: the LIBERO object categories distractors are drawn from: the original LIBERO grocery
#: items (HOPE) and mugs, small enough to stand between a task's objects
DISTRACTOR_POOL: tuple[str, ...] = (
    "alphabet_soup", "bbq_sauce", "butter", "chocolate_pudding", "cookies", "cream_cheese", "ketchup",
    "macaroni_and_cheese", "milk", "orange_juice", "popcorn", "salad_dressing", "tomato_sauce",
    "red_coffee_mug", "porcelain_mug", "white_yellow_mug")
#: the name prefix of a distractor object in the rebuilt problem
PREFIX = "tfp_distractor"
#: clearance (m) kept between a distractor's box and any other object's or the robot's
CLEARANCE = 0.015
#: how far (m) beyond the task objects' footprint a distractor may stand
MARGIN = 0.06
#: how far (m) the sampler's region reaches beyond the task's regions: wide, so LIBERO's
#: sampler (which keeps objects apart and gives up after 5,000 tries) always finds room
#: for five distractors beside a crowded layout; :func:`place` then moves them
SAMPLER_MARGIN = 0.3
#: candidate placements tried per distractor
TRIES = 400


def distractor_names(classes: tuple[str, ...]) -> list[str]:
    """The object names of the distractors ``classes`` in the rebuilt problem."""
    return [f"{PREFIX}_{i}_{c}" for i, c in enumerate(classes)]


def category_rng(suite: str, task_id: int, count: int) -> np.random.Generator:
    """The stream that picks a task's distractor categories: one set per (suite, task,
    count), so an evaluation rebuilds a task's scene once per level, not per episode
    (LIBERO-plus, too, fixes its added objects per task variant); where they stand is
    drawn per episode."""
    suite_index = int.from_bytes(suite.encode()[:8].ljust(8, b"\0"), "little")
    return np.random.default_rng(np.random.SeedSequence([PERTURB_STREAM, suite_index, int(task_id), int(count)]))


def choose_classes(problem: dict[str, Any], count: int, rng: np.random.Generator) -> tuple[str, ...]:
    """``count`` distinct categories of ``DISTRACTOR_POOL`` that the task has none of."""
    have = set(problem["objects"]) | set(problem["fixtures"])
    pool = [c for c in DISTRACTOR_POOL if c not in have]
    if count > len(pool):
        raise ValueError(f"the task leaves {len(pool)} distractor categories, {count} asked for")
    return tuple(pool[i] for i in rng.choice(len(pool), size=count, replace=False))


def _block(text: str, key: str) -> tuple[int, int]:
    """(start, end) of the top-level ``(:key ...)`` block of a BDDL text (end: its ``)``)."""
    m = re.search(r"\(:" + re.escape(key) + r"\b", text)
    if m is None:
        raise ValueError(f"the BDDL problem has no (:{key} ...) block")
    depth = 0
    for i in range(m.start(), len(text)):
        depth += {"(": 1, ")": -1}.get(text[i], 0)
        if depth == 0:
            return m.start(), i
    raise ValueError(f"the BDDL problem's (:{key} ...) block is not closed")


def _insert(text: str, key: str, lines: list[str]) -> str:
    _, end = _block(text, key)
    return text[:end] + "".join(f"  {line}\n" for line in lines) + text[end:]


def with_distractors(text: str, problem: dict[str, Any], classes: tuple[str, ...]) -> str:
    """The BDDL problem ``text`` with one object of each of ``classes`` added, each
    placed by LIBERO's sampler in a region spanning every sampled region of the
    workspace the task's objects stand on, widened by ``SAMPLER_MARGIN`` (the position is
    overwritten per episode, see :func:`place`; the sampler gives the height and upright
    pose)."""
    ranges = [(r["target"], np.asarray(r["ranges"], np.float64)) for r in problem["regions"].values()
              if r.get("ranges") and r.get("target") in {n for names in problem["fixtures"].values() for n in names}]
    if not ranges:
        raise ValueError("the BDDL problem has no region on a fixture to place distractors on")
    target = Counter(t for t, _ in ranges).most_common(1)[0][0]
    box = np.concatenate([r for t, r in ranges if t == target])
    lo, hi = box[:, :2].min(0) - SAMPLER_MARGIN, box[:, 2:].max(0) + SAMPLER_MARGIN
    region = f"{PREFIX}_region"
    out = _insert(text, "regions", [f"({region}", f"    (:target {target})",
                                     f"    (:ranges (({lo[0]:.4f} {lo[1]:.4f} {hi[0]:.4f} {hi[1]:.4f})))", ")"])
    names = distractor_names(classes)
    out = _insert(out, "objects", [f"{n} - {c}" for n, c in zip(names, classes)])
    return _insert(out, "init", [f"(On {n} {target}_{region})" for n in names])


def write_problem(bddl_file: str, problem: dict[str, Any], classes: tuple[str, ...], folder: str) -> str:
    """Write the task's problem with ``classes`` added into ``folder``; returns its path."""
    with open(bddl_file) as f:
        text = with_distractors(f.read(), problem, classes)
    os.makedirs(folder, exist_ok=True)
    stem = os.path.splitext(os.path.basename(bddl_file))[0]
    path = os.path.join(folder, f"{stem}__{'_'.join(classes)}.bddl")
    tmp = f"{path}.{os.getpid()}.tmp"
    with open(tmp, "w") as f:
        f.write(text)
    os.replace(tmp, path)
    return path


def _overlap(lo: np.ndarray, hi: np.ndarray, boxes: list[tuple[np.ndarray, np.ndarray]], dims: int) -> bool:
    """Whether box (lo, hi) comes within ``CLEARANCE`` of any of ``boxes`` in the first
    ``dims`` coordinates (2: footprints, so nothing dropped or settling lands on it)."""
    return any(bool((lo[:dims] < b_hi[:dims] + CLEARANCE).all() and (hi[:dims] > b_lo[:dims] - CLEARANCE).all())
               for b_lo, b_hi in boxes)


def _gap(lo: np.ndarray, hi: np.ndarray, boxes: list[tuple[np.ndarray, np.ndarray]], dims: int) -> float:
    """The smallest separation of box (lo, hi) from ``boxes`` (negative: overlap)."""
    return min((float(np.max(np.maximum(b_lo[:dims] - hi[:dims], lo[:dims] - b_hi[:dims]))) for b_lo, b_hi in boxes),
               default=np.inf)


def robot_boxes(e: Any) -> list[tuple[np.ndarray, np.ndarray]]:
    """World boxes of the arm's and gripper's colliding geoms (the pedestal left out)."""
    import mujoco

    m, d = e.sim.model._model, e.sim.data._data
    out = []
    for g in range(m.ngeom):
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, int(m.geom_bodyid[g])) or ""
        if not (m.geom_contype[g] or m.geom_conaffinity[g]) or not name.startswith(("robot0_link", "robot0_right_hand",
                                                                                     "gripper")):
            continue
        r = float(m.geom_rbound[g])
        out.append((d.geom_xpos[g] - r, d.geom_xpos[g] + r))
    return out


def place(e: Any, objects: list[str], fixtures: list[str], names: list[str],
          rng: np.random.Generator) -> list[list[float]]:
    """Set each distractor ``names`` on the workspace at a point drawn uniformly over the
    footprint of the task's ``objects`` widened by ``MARGIN``, the first of ``TRIES``
    draws whose footprint keeps ``CLEARANCE`` from the footprint of every object and
    fixture of the task and earlier distractor, and whose box keeps it from the arm (the
    most clear draw when none does); height and orientation stay the sampler's. Returns
    the (x, y) of each, rounded for ``info``."""
    own = [body_aabb(e, n) for n in objects]
    boxes = own + [body_aabb(e, n) for n in fixtures]
    arm = robot_boxes(e)
    foot = np.array([b[0][:2] for b in own] + [b[1][:2] for b in own])
    lo, hi = foot.min(0) - MARGIN, foot.max(0) + MARGIN
    placed = []
    for name in names:
        qa, va = free_joint(e, name)
        b_lo, b_hi = body_aabb(e, name)
        at = e.sim.data.qpos[qa:qa + 2].copy()
        best, best_gap = None, -np.inf
        for _ in range(TRIES):
            xy = rng.uniform(lo, hi)
            d = np.r_[xy - at, 0.0]
            if not _overlap(b_lo + d, b_hi + d, boxes, 2) and not _overlap(b_lo + d, b_hi + d, arm, 3):
                best = xy
                break
            gap = min(_gap(b_lo + d, b_hi + d, boxes, 2), _gap(b_lo + d, b_hi + d, arm, 3))
            if gap > best_gap:
                best, best_gap = xy, gap
        d = np.r_[best - at, 0.0]
        e.sim.data.qpos[qa:qa + 2] = best
        e.sim.data.qvel[va:va + 6] = 0.0
        boxes.append((b_lo + d, b_hi + d))
        placed.append([round(float(best[0]), 4), round(float(best[1]), 4)])
    e.sim.forward()
    return placed
