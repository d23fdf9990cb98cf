"""The distractor survey of the LIBERO suites: for every task, a layout episode with
distractor objects (the first test seed whose layout draw is ``distractors``, stored init
state 0): whether the reset works, how far the task's objects stand from where the clean
episode has them, the smallest gap between a distractor's footprint and the task's
(the placement keeps 1.5 cm where it can), the extra settle steps and the speed of the
fastest object after them. One line per task.

    .venv/bin/python scripts/libero_distractor_survey.py                       # 4 suites x 10 tasks at level 5
    .venv/bin/python scripts/libero_distractor_survey.py --suites goal --level 3
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import tfp_bench  # noqa: F401  (registers the ids)
from tfp_bench.envs.libero import distractors
from tfp_bench.envs.libero.geometry import body_aabb
from tfp_bench.envs.libero.suites import SUITES, TASKS_PER_SUITE
from tfp_bench.envs.perturbation import LAYOUT_KINDS, Perturbation, draw
from tfp_bench.core.seeds import TEST_SEED_START


def footprint_gap(env, names: list[str]) -> float:
    """The smallest (x, y) separation (m) of the distractors ``names`` from the task's objects."""
    e = env.unwrapped.sim_env
    boxes = [body_aabb(e, n) for n in env.unwrapped.task.movable()]
    gaps = []
    for n in names:
        lo, hi = body_aabb(e, n)
        gaps.append(min(float(np.max(np.maximum(b_lo[:2] - hi[:2], lo[:2] - b_hi[:2]))) for b_lo, b_hi in boxes))
    return min(gaps)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--suites", nargs="+", default=list(SUITES), choices=list(SUITES))
    ap.add_argument("--level", type=int, default=5, choices=range(1, 6))
    args = ap.parse_args()
    p = Perturbation("layout", args.level)
    seed = next(s for s in range(TEST_SEED_START, TEST_SEED_START + 1000)
                if draw(p, p.rng(s), layout_kinds=LAYOUT_KINDS)["kind"] == "distractors")
    for suite in args.suites:
        for task_id in range(TASKS_PER_SUITE):
            t0 = time.time()
            env = gym.make(f"TFP/LIBERO-{suite.capitalize()}-v0", obs_mode="state", task_id=task_id)
            clean, _ = env.reset(seed=seed, options={"init_state": 0})
            obs, info = env.reset(seed=seed, options={"init_state": 0, "perturbation": p.name})
            names = distractors.distractor_names(tuple(info["perturbation"]["objects"]))
            moved = float(np.abs(obs["objects"] - clean["objects"]).max())
            speed = max(env.unwrapped._speeds().values())
            print(f"{suite} task {task_id}: {len(names)} distractors ({', '.join(info['perturbation']['objects'])}), "
                  f"task objects moved {moved:.1e} m, smallest footprint gap {footprint_gap(env, names):.3f} m, "
                  f"settle steps {info['settle_steps']}, fastest object {speed:.3f} m/s, {time.time() - t0:.1f} s",
                  flush=True)
            env.close()


if __name__ == "__main__":
    main()
