"""TFP/ShellGameTouch-v0 steps/s (state and rgb, resets included) side by side in one run
with ManiSkill's own PickCube-v1 on the same CPU backend.

    .venv/bin/python benchmarks/shellgame_throughput.py [--steps 900] [--rgb-steps 180]

Each env runs seeded random actions; an episode that ends is reset and the reset counts in
the time (ShellGameTouch episodes are 90 steps; PickCube-v1's 50). ShellGameTouch's rgb
mode renders two 128x128 cameras (base + hand), PickCube-v1's one (base): the table also
gives ShellGameTouch with one camera (robot ``panda``) for a like-for-like ratio. The cores
are shared and noisy: read the ratios, not the absolute numbers.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import tfp_bench  # noqa: F401  (registers TFP/ShellGameTouch-v0)


def _done(term, trunc) -> bool:
    return bool(np.asarray(term).any() or np.asarray(trunc).any())


def run(env, steps: int, seed: int = 0) -> tuple[float, int]:
    """(steps/s including resets, number of resets) over ``steps`` random-action steps."""
    rng = np.random.default_rng(seed)
    low, high = env.action_space.low, env.action_space.high
    env.reset(seed=seed)
    resets = 0
    t0 = time.perf_counter()
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(rng.uniform(low, high).astype(np.float32))
        if _done(term, trunc):
            env.reset()
            resets += 1
    return steps / (time.perf_counter() - t0), resets


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=900, help="state-mode steps per env")
    p.add_argument("--rgb-steps", type=int, default=180, help="rgb-mode steps per env")
    args = p.parse_args()
    import mani_skill.envs  # noqa: F401  (registers PickCube-v1)

    rows = []
    cases = [
        ("TFP/ShellGameTouch-v0", "state", {"obs_mode": "state"}, args.steps),
        ("PickCube-v1", "state", {"obs_mode": "state", "sim_backend": "physx_cpu"}, args.steps),
        ("TFP/ShellGameTouch-v0", "rgb (2 cams)", {"obs_mode": "rgb"}, args.rgb_steps),
        ("TFP/ShellGameTouch-v0", "rgb (1 cam)", {"obs_mode": "rgb", "robot_uids": "panda"}, args.rgb_steps),
        ("PickCube-v1", "rgb (1 cam)", {"obs_mode": "rgb", "sim_backend": "physx_cpu",
                                        "sensor_configs": {"width": 128, "height": 128}}, args.rgb_steps),
    ]
    for env_id, label, kw, steps in cases:
        env = gym.make(env_id, **kw)
        rate, resets = run(env, steps)
        env.close()
        rows.append((env_id, label, rate, resets))
    ref = {label: rate for env_id, label, rate, _ in rows if env_id == "PickCube-v1"}
    print(f"{'env':24s} {'mode':14s} {'steps/s':>9s} {'resets':>7s} {'vs PickCube':>12s}")
    for env_id, label, rate, resets in rows:
        base = ref["state"] if label == "state" else ref["rgb (1 cam)"]
        print(f"{env_id:24s} {label:14s} {rate:9.1f} {resets:7d} {rate / base:11.2f}x")


if __name__ == "__main__":
    main()
