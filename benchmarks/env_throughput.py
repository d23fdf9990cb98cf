"""Env steps/s for each A1 task and obs mode, side by side in one run with a raw MuJoCo
loop over the same model (mj_step x substeps + the same renders) and, where installed,
ManiSkill's PickCube-v1 on CPU.

    .venv/bin/python benchmarks/env_throughput.py [--steps 300]

Targets (issue 2): env / raw-MuJoCo >= 0.8 in every mode; state steps/s >= 2x
PickCube-v1 state; two-camera rgb steps/s >= 5x PickCube-v1 one-camera rgb. The cores
are shared and noisy: read the ratios, not the absolute numbers.
"""

from __future__ import annotations

import argparse
import time

import tfp_bench  # noqa: F401  (first: chooses the headless GL backend before mujoco loads)

import gymnasium as gym
import mujoco
import numpy as np
from tfp_bench.envs import A1_ENV_IDS, expert_rng, make_expert
from tfp_bench.envs.a1.arm import FINGER_TRAVEL
from tfp_bench.envs.a1.base import CAMERAS, OBS_MODES


def expert_actions(env_id: str, n: int) -> np.ndarray:
    env = gym.make(env_id)
    env.reset(seed=0)
    ex = make_expert(env_id, expert_rng(0))
    ex.reset(env)
    acts = np.stack([ex.act(env) for _ in range(n)])
    env.close()
    return acts


def time_env(env_id: str, mode: str, actions: np.ndarray) -> float:
    env = gym.make(env_id, obs_mode=mode, max_episode_steps=10**9)
    env.reset(seed=0)
    t0 = time.perf_counter()
    for a in actions:
        env.step(a)
    dt = time.perf_counter() - t0
    env.close()
    return len(actions) / dt


def time_raw(env_id: str, mode: str, actions: np.ndarray) -> float:
    u = gym.make(env_id).unwrapped
    u.reset(seed=0)
    model, data = u.model, mujoco.MjData(u.model)
    data.qpos[:] = u.data.qpos
    n_sub = u.config.n_substeps
    renderer = None
    if mode != "state":
        renderer = mujoco.Renderer(model, *u.config.image_size)
    t0 = time.perf_counter()
    for a in actions:
        data.ctrl[:6] = a[:6]
        data.ctrl[6:] = FINGER_TRAVEL * (1 - a[6])
        mujoco.mj_step(model, data, nstep=n_sub)
        if renderer is not None:
            for cam in CAMERAS:
                renderer.update_scene(data, camera=cam)
                renderer.render()
    dt = time.perf_counter() - t0
    if renderer is not None:
        renderer.close()
    u.close()
    return len(actions) / dt


def time_pickcube(mode: str, steps: int) -> float | None:
    try:
        import mani_skill.envs  # noqa: F401
    except Exception:
        return None
    kw = {"obs_mode": "state"} if mode == "state" else {"obs_mode": "rgb", "sensor_configs": {"width": 128, "height": 128}}
    env = gym.make("PickCube-v1", sim_backend="physx_cpu", **kw)
    env.reset(seed=0)
    t0 = time.perf_counter()
    for i in range(steps):
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        if bool(np.asarray(term).any() or np.asarray(trunc).any()):
            env.reset()
    dt = time.perf_counter() - t0
    env.close()
    return steps / dt


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=300)
    args = p.parse_args()
    pick = {m: time_pickcube(m, args.steps) for m in ("state", "rgb")}
    print(f"{'env':28s} {'mode':10s} {'env st/s':>9s} {'raw st/s':>9s} {'env/raw':>8s} {'vs PickCube':>12s}")
    for env_id in A1_ENV_IDS:
        acts = expert_actions(env_id, args.steps)
        for mode in OBS_MODES:
            e, r = time_env(env_id, mode, acts), time_raw(env_id, mode, acts)
            ref = pick["state" if mode == "state" else "rgb"]
            vs = f"{e / ref:.2f}x" if ref else "n/a"
            print(f"{env_id:28s} {mode:10s} {e:9.1f} {r:9.1f} {e / r:8.2f} {vs:>12s}")
    for m, v in pick.items():
        print(f"PickCube-v1 ({m}{', 1 camera 128x128' if m == 'rgb' else ''}): "
              + (f"{v:.1f} steps/s" if v else "ManiSkill not installed (pip install -e '.[maniskill]')"))


if __name__ == "__main__":
    main()
