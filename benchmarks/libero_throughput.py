"""LIBERO env steps/s through ``TFP/LIBERO-*`` against LIBERO's own ``OffScreenRenderEnv``
stepped with the same actions, in state and rgb mode, and the reset times of both (ours
re-poses the scene, ``hard_reset=False``; LIBERO's default rebuilds it).

    .venv/bin/python benchmarks/libero_throughput.py [--steps 100] [--suite spatial] [--size 128]

Target (the LIBERO issue): ours / LIBERO's own >= 0.9 in both modes. The two are timed
alternately, best of ``--repeats`` each, in one run; the cores are shared and noisy, so
read the ratios, not the absolute numbers.
"""

from __future__ import annotations

import argparse
import time

import tfp_bench  # noqa: F401  (first: chooses the headless GL backend before mujoco loads)

import gymnasium as gym
import numpy as np
from tfp_bench.envs.libero.env import CAMERAS
from tfp_bench.envs.libero.suites import WAIT_ACTION, WAIT_STEPS, libero_modules, suite_tasks
from tfp_bench.core.seeds import TEST_SEED_START

IDS = {"spatial": "TFP/LIBERO-Spatial-v0", "object": "TFP/LIBERO-Object-v0", "goal": "TFP/LIBERO-Goal-v0",
       "long": "TFP/LIBERO-Long-v0"}


def libero_own(suite: str, rgb: bool, size: int, hard_reset: bool = False):
    task = suite_tasks(suite)[0]
    return libero_modules().OffScreenRenderEnv(
        bddl_file_name=task.bddl_file, hard_reset=hard_reset, horizon=10**6, ignore_done=True,
        use_camera_obs=rgb, has_offscreen_renderer=rgb, camera_names=list(CAMERAS.values()),
        camera_heights=size, camera_widths=size), task


def time_ours(suite: str, mode: str, size: int, actions: np.ndarray) -> float:
    env = gym.make(IDS[suite], task_id=0, obs_mode=mode, image_size=(size, size), max_episode_steps=10**9)
    env.reset(seed=TEST_SEED_START)
    t0 = time.perf_counter()
    for a in actions:
        env.step(a)
    dt = time.perf_counter() - t0
    env.close()
    return len(actions) / dt


def time_theirs(suite: str, rgb: bool, size: int, actions: np.ndarray) -> float:
    env, task = libero_own(suite, rgb, size)
    env.reset()
    env.set_init_state(task.init_states[0])
    for _ in range(WAIT_STEPS):
        env.step(WAIT_ACTION)
    t0 = time.perf_counter()
    for a in actions:
        env.step(a)
    dt = time.perf_counter() - t0
    env.close()
    return len(actions) / dt


def reset_times(suite: str, n: int) -> dict[str, float]:
    """Seconds per episode start (reset, init state, wait steps), state mode."""
    out = {}
    env = gym.make(IDS[suite], task_id=0)
    env.reset(seed=TEST_SEED_START)
    t0 = time.perf_counter()
    for k in range(n):
        env.reset(seed=TEST_SEED_START + k)
    out["ours (re-pose)"] = (time.perf_counter() - t0) / n
    env.close()
    for hard in (False, True):
        theirs, task = libero_own(suite, False, 128, hard_reset=hard)
        theirs.reset()
        t0 = time.perf_counter()
        for k in range(n):
            theirs.reset()
            theirs.set_init_state(task.init_states[k])
            for _ in range(WAIT_STEPS):
                theirs.step(WAIT_ACTION)
        out[f"LIBERO's own, hard_reset={hard}"] = (time.perf_counter() - t0) / n
        theirs.close()
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--suite", default="spatial", choices=list(IDS))
    ap.add_argument("--size", type=int, default=128, help="camera height and width in rgb mode")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--resets", type=int, default=3)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, size=(args.steps, 7)) * 0.3
    print(f"LIBERO {args.suite} task 0, {args.steps} steps of the same actions, best of {args.repeats}")
    for mode, rgb in (("state", False), ("rgb", True)):
        ours, theirs = 0.0, 0.0
        for _ in range(args.repeats):
            ours = max(ours, time_ours(args.suite, mode, args.size, actions))
            theirs = max(theirs, time_theirs(args.suite, rgb, args.size, actions))
        cams = f" (2 cameras, {args.size} px)" if rgb else ""
        print(f"  {mode:5s}{cams}: ours {ours:6.1f} steps/s, LIBERO's own {theirs:6.1f}, ratio {ours / theirs:.2f}")
    for name, sec in reset_times(args.suite, args.resets).items():
        print(f"  episode start, {name}: {sec:.2f} s")


if __name__ == "__main__":
    main()
