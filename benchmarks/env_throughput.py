"""Env steps/s for each A1 task and obs mode, side by side in one run with a raw MuJoCo
loop over the same model (mj_step x substeps + the same renders) and, where installed,
ManiSkill's PickCube-v1 on CPU; and, per A1 task, ``control_mode="ee_delta"`` (TCP
target deltas, IK inside the env) against ``control_mode="joint_pos"``, state obs, each
replaying its own expert's actions.

    .venv/bin/python benchmarks/env_throughput.py [--steps 300]

Targets (issue 2): env / raw-MuJoCo >= 0.8 in every mode; state steps/s >= 2x
PickCube-v1 state; two-camera rgb steps/s >= 5x PickCube-v1 one-camera rgb;
ee_delta / joint_pos >= 0.8. The cores are shared and noisy: read the ratios, not the
absolute numbers (the ee comparison alternates the two modes and keeps each one's best
of ``--repeats`` runs).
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


def expert_actions(env_id: str, n: int, control_mode: str = "joint_pos") -> np.ndarray:
    env = gym.make(env_id, control_mode=control_mode)
    env.reset(seed=0)
    ex = make_expert(env_id, expert_rng(0))
    ex.reset(env)
    acts = np.stack([ex.act(env) for _ in range(n)])
    env.close()
    return acts


def time_env(env_id: str, mode: str, actions: np.ndarray, control_mode: str = "joint_pos") -> float:
    env = gym.make(env_id, obs_mode=mode, max_episode_steps=10**9, control_mode=control_mode)
    env.reset(seed=0)
    t0 = time.perf_counter()
    for a in actions:
        env.step(a)
    dt = time.perf_counter() - t0
    env.close()
    return len(actions) / dt


def time_raw(env_id: str, mode: str, actions: np.ndarray) -> float:
    u = gym.make(env_id, control_mode="joint_pos").unwrapped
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


def time_controller(env_id: str, actions: np.ndarray) -> float:
    """Microseconds per step of the ``ee_delta`` controller alone (target update + IK)."""
    env = gym.make(env_id, control_mode="ee_delta")
    env.reset(seed=0)
    ctrl = env.unwrapped.ee_controller
    acts = [np.asarray(a, dtype=np.float64) for a in actions]
    t0 = time.perf_counter()
    for a in acts:
        ctrl.step(a)
    dt = time.perf_counter() - t0
    env.close()
    return 1e6 * dt / len(acts)


def control_mode_ratio(env_id: str, steps: int, repeats: int) -> tuple[float, float, float]:
    """Best-of-``repeats`` state steps/s of ``joint_pos`` and ``ee_delta`` (alternated), and
    the controller's microseconds per step."""
    acts = {m: expert_actions(env_id, steps, m) for m in ("joint_pos", "ee_delta")}
    best = {m: 0.0 for m in acts}
    for _ in range(repeats):
        for m, a in acts.items():
            best[m] = max(best[m], time_env(env_id, "state", a, control_mode=m))
    return best["joint_pos"], best["ee_delta"], time_controller(env_id, acts["ee_delta"])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=300)
    p.add_argument("--repeats", type=int, default=3, help="alternated runs per control mode (best kept)")
    p.add_argument("--only-control-modes", action="store_true", help="run only the ee_delta / joint_pos table")
    args = p.parse_args()
    print(f"{'env':28s} {'joint_pos st/s':>15s} {'ee_delta st/s':>14s} {'ee/joint':>9s} {'IK us/step':>11s}"
          "   (state obs, target ee/joint >= 0.8)")
    for env_id in A1_ENV_IDS:
        j, e, us = control_mode_ratio(env_id, args.steps, args.repeats)
        print(f"{env_id:28s} {j:15.1f} {e:14.1f} {e / j:9.2f} {us:11.1f}")
    if args.only_control_modes:
        return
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
