"""TFP/ShellGameTouch-v0 steps/s (state and rgb, resets included) side by side in one run
with ManiSkill's own PickCube-v1 on the same CPU backend.

    .venv/bin/python benchmarks/shellgame_throughput.py [--steps 900] [--rgb-steps 180]

Each env runs seeded random actions; an episode that ends is reset and the reset counts in
the time (ShellGameTouch episodes are 90 steps; PickCube-v1's 50). ShellGameTouch's rgb
mode renders two 128x128 cameras (base + hand), PickCube-v1's one (base): the table also
gives ShellGameTouch with one camera (robot ``panda``) for a like-for-like ratio.
ShellGameTouch's default controller is ``pd_ee_target_delta_pos`` (an IK solve per step),
PickCube-v1's ``pd_joint_delta_pos``: the row "state, ee ctrl" runs PickCube-v1 with the
same end-effector controller. The cores are shared and noisy: read the ratios, not the
absolute numbers.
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
        ("PickCube-v1", "state, ee ctrl", {"obs_mode": "state", "sim_backend": "physx_cpu",
                                           "control_mode": "pd_ee_target_delta_pos"}, args.steps),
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
    for rebuild in (True, False):
        env = gym.make("TFP/ShellGameTouch-v0", rebuild_on_reset=rebuild)
        env.reset(seed=0)
        t0 = time.perf_counter()
        for seed in range(1, 21):
            env.reset(seed=seed)
        print(f"ShellGameTouch reset, rebuild_on_reset={rebuild}: {(time.perf_counter() - t0) / 20 * 1e3:.1f} ms")
        env.close()
    rate = {(env_id, label): r for env_id, label, r, _ in rows}
    print(f"{'env':24s} {'mode':16s} {'steps/s':>9s} {'resets':>7s}")
    for env_id, label, r, resets in rows:
        print(f"{env_id:24s} {label:16s} {r:9.1f} {resets:7d}")
    sg, pc = "TFP/ShellGameTouch-v0", "PickCube-v1"
    print("ratios (same run):")
    for a, b, what in [(("state", sg), ("state", pc), "state vs PickCube state (its default joint controller)"),
                       (("state", sg), ("state, ee ctrl", pc), "state vs PickCube state, same ee controller"),
                       (("rgb (2 cams)", sg), ("rgb (1 cam)", pc), "rgb 2 cameras vs PickCube rgb 1 camera"),
                       (("rgb (1 cam)", sg), ("rgb (1 cam)", pc), "rgb 1 camera vs PickCube rgb 1 camera")]:
        print(f"  ShellGameTouch {what}: {rate[(a[1], a[0])] / rate[(b[1], b[0])]:.2f}x")


if __name__ == "__main__":
    main()
