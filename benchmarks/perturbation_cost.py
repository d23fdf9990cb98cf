"""The perturbation layer's cost per rgb step: ObjectSwap-v1 (two cameras) stepped clean
and under each dimension, one run, alternating conditions and keeping each one's best of
``--repeats``; the ratio perturbed / clean steps/s is what to read (the cores are shared).

    .venv/bin/python benchmarks/perturbation_cost.py [--steps 200] [--size 64 128]

Target (the perturbation issue): the noise dimension must not dominate an rgb step, i.e.
noise / clean >= 0.8 at the track's image size; the model edits (camera, light,
background) cost nothing per step.
"""

from __future__ import annotations

import argparse
import time

import tfp_bench  # noqa: F401  (first: chooses the headless GL backend before mujoco loads)

import gymnasium as gym
import numpy as np

ENV_ID = "TFP/ObjectSwap-v1"
CONDITIONS = (None, "camera:5", "light:5", "background:5", "noise:5", "language:5")
NOISE_SEEDS = {"gaussian_noise": None, "gaussian_blur": None, "motion_blur": None}


def steps_per_s(env, seed: int, actions: np.ndarray, perturbation: str | None) -> float:
    env.reset(seed=seed, options={"perturbation": perturbation})
    t = time.perf_counter()
    for a in actions:
        env.step(a)
    return len(actions) / (time.perf_counter() - t)


def noise_seed(env, kind: str) -> int:
    """A seed whose noise:5 draw is ``kind`` (the kind is drawn per episode)."""
    for seed in range(1_000_000, 1_000_200):
        _, info = env.reset(seed=seed, options={"perturbation": "noise:5"})
        if info["perturbation"]["kind"] == kind:
            return seed
    raise RuntimeError(f"no seed draws {kind}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--size", type=int, nargs="+", default=[64, 128])
    args = ap.parse_args()
    for size in args.size:
        env = gym.make(ENV_ID, obs_mode="rgb", image_size=(size, size), perturbation="camera:1")
        actions = np.stack([env.action_space.sample() * 0.2 for _ in range(args.steps)])
        conds = [(c, 1_000_000) for c in CONDITIONS if c != "noise:5"]
        conds += [("noise:5", noise_seed(env, k)) for k in NOISE_SEEDS]
        labels = [c or "clean" for c, _ in conds[:-3]] + [f"noise:5 {k}" for k in NOISE_SEEDS]
        best = {lab: 0.0 for lab in labels}
        for _ in range(args.repeats):
            for lab, (cond, seed) in zip(labels, conds):
                best[lab] = max(best[lab], steps_per_s(env, seed, actions, cond))
        env.close()
        print(f"{ENV_ID} rgb {size}x{size}, two cameras, best of {args.repeats} x {args.steps} steps")
        for lab in labels:
            print(f"  {lab:24s} {best[lab]:7.1f} steps/s   {best[lab] / best['clean']:.2f}x clean")


if __name__ == "__main__":
    main()
