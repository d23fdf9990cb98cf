"""The perturbation layer's cost per rgb step: ObjectSwap-v1 (two cameras) stepped clean
and under each dimension, one run, alternating conditions and keeping each one's best of
``--repeats``; the ratio perturbed / clean steps/s is what to read (the cores are shared).

    .venv/bin/python benchmarks/perturbation_cost.py [--steps 200] [--size 64 128]

Target (the perturbation issue): the noise dimension must not dominate an rgb step, i.e.
noise / clean >= 0.8 at the track's image size; the model edits (camera, light,
background) cost nothing per step. A second table times each noise kind's corruption of
one frame on its own (best of many calls) against the best clean rgb step: steadier than
whole-episode rates when other jobs share the cores.
"""

from __future__ import annotations

import argparse
import time

import tfp_bench  # noqa: F401  (first: chooses the headless GL backend before mujoco loads)

import gymnasium as gym
import numpy as np

ENV_ID = "TFP/ObjectSwap-v1"
CONDITIONS = (None, "camera:5", "light:5", "background:5", "noise:5", "language:5")
from tfp_bench.envs.perturbation.noise import corrupt
from tfp_bench.envs.perturbation.spec import NOISE_KINDS, NOISE_SCALE


def steps_per_s(env, seed: int, actions: np.ndarray, perturbation: str | None) -> float:
    env.reset(seed=seed, options={"perturbation": perturbation})
    t = time.perf_counter()
    for a in actions:
        env.step(a)
    return len(actions) / (time.perf_counter() - t)


def _timed(fn) -> float:
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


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
        n_plain = len(conds)
        conds += [("noise:5", noise_seed(env, k)) for k in NOISE_KINDS]
        labels = [c or "clean" for c, _ in conds[:n_plain]] + [f"noise:5 {k}" for k in NOISE_KINDS]
        best = {lab: 0.0 for lab in labels}
        for _ in range(args.repeats):
            for lab, (cond, seed) in zip(labels, conds):
                best[lab] = max(best[lab], steps_per_s(env, seed, actions, cond))
        frame, _ = env.reset(seed=1_000_000)
        step_s = min(_timed(lambda: env.step(actions[0])) for _ in range(50))
        env.close()
        print(f"{ENV_ID} rgb {size}x{size}, two cameras, best of {args.repeats} x {args.steps} steps")
        for lab in labels:
            print(f"  {lab:24s} {best[lab]:7.1f} steps/s   {best[lab] / best['clean']:.2f}x clean")
        print(f"  one frame's corruption at level 5 against one clean rgb step ({1e3 * step_s:.2f} ms, best of 50)")
        img = frame["front_rgb"]
        for kind in NOISE_KINDS:
            unit, per_level = NOISE_SCALE[kind]
            rng = np.random.default_rng(0)
            t = min(_timed(lambda: corrupt(img, kind, 5 * per_level, 30.0, rng)) for _ in range(50))
            print(f"  {kind:24s} {1e3 * t:7.3f} ms   step with it {step_s / (step_s + t):.2f}x clean")


if __name__ == "__main__":
    main()
