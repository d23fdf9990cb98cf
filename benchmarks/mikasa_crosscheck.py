"""Cross-check TFP/ShellGameTouch-v0 against MIKASA-Robo's original ShellGameTouch-v0.

The original downloads the YCB mug at run time; here a mug mesh is generated in code
(trimesh; an upright mug, origin at its centre, 0.08 m tall, collision as separate convex
pieces) into a private ManiSkill asset folder (``MS_ASSET_DIR``), so nothing is fetched.
The same scripted expert logic (``ShellGameExpert``) drives both envs through a small
adapter that reads the original's internals, and the script prints, per env: success
rate, mean success step, the cue timing (the step at which the mugs come down) and how
far the mugs have moved from where they were placed by step 10 (the original's mugs are
dynamic bodies lifted 1000 m: they fall during the cue, come back with that velocity and
slide, the one over the ball differently from the others).

    .venv/bin/pip install --no-deps mikasa-robo-suite==1.0.0   # scripts/setup.sh does this
    .venv/bin/python benchmarks/mikasa_crosscheck.py [--episodes 20] [--json out.json]

It re-executes itself with ``MS_ASSET_DIR`` set before ManiSkill is imported.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

MUG_ID = "025_mug"


def write_mug_assets(root: Path) -> None:
    """ManiSkill's YCB layout with one generated mug: info_pick_v0.json + models/025_mug."""
    import trimesh

    r_out, r_in, h, base = 0.042, 0.036, 0.08, 0.008
    wall = trimesh.creation.annulus(r_min=r_in, r_max=r_out, height=h - base)
    wall.apply_translation([0, 0, base / 2])
    bottom = trimesh.creation.cylinder(radius=r_out, height=base)
    bottom.apply_translation([0, 0, -h / 2 + base / 2])
    handle = trimesh.creation.box([0.024, 0.012, 0.05])
    handle.apply_translation([r_out + 0.012, 0, 0])
    visual = trimesh.util.concatenate([wall, bottom, handle])
    pieces = [bottom, handle]   # collision: separate convex pieces (the wall as 16 boxes)
    n = 16
    for i in range(n):
        theta = 2 * np.pi * i / n
        seg = trimesh.creation.box([r_out - r_in, 2 * r_out * np.tan(np.pi / n) + 2e-3, h - base])
        seg.apply_transform(trimesh.transformations.rotation_matrix(theta, [0, 0, 1]))
        seg.apply_translation([(r_out + r_in) / 2 * np.cos(theta), (r_out + r_in) / 2 * np.sin(theta), base / 2])
        pieces.append(seg)
    model = root / "assets/mani_skill2_ycb/models" / MUG_ID
    model.mkdir(parents=True, exist_ok=True)
    visual.export(model / "textured.obj")
    trimesh.util.concatenate(pieces).export(model / "collision.ply")
    lo, hi = visual.bounds
    info = {MUG_ID: {"bbox": {"min": lo.tolist(), "max": hi.tolist()}, "scales": [1.0], "density": 600}}
    (root / "assets/mani_skill2_ycb/info_pick_v0.json").write_text(json.dumps(info))


class _MikasaConfig:
    """The fields of ``ShellGameConfig`` that ``ShellGameExpert`` reads, from the original env."""

    def __init__(self, u) -> None:
        self.control_mode = u.control_mode
        freq = getattr(u, "control_freq", None)
        if not freq or freq <= 0:
            raise RuntimeError(f"the original env reports no usable control frequency (control_freq={freq!r}); "
                               f"cannot give the expert its control interval")
        self.control_dt = 1.0 / float(freq)   # seconds per env step (one controller update)


class MikasaView:
    """What ``ShellGameExpert`` reads, taken from the original env's internals."""

    def __init__(self, env) -> None:
        self.env = env
        self.u = env.unwrapped
        self.config = _MikasaConfig(self.u)

    @property
    def unwrapped(self):
        return self

    @property
    def oracle_index(self) -> int:
        return int(self.u.oracle_info[0])

    def mug_positions(self) -> np.ndarray:
        out = []
        for m in (self.u.mug_left, self.u.mug_center, self.u.mug_right):
            p = m.pose.p[0].cpu().numpy().astype(np.float64)
            if p[2] > 100:
                p[2] -= self.u.HEIGHT_OFFSET
            out.append(p)
        return np.array(out)

    def controller_target(self) -> np.ndarray:
        ctrl = self.u.agent.controller.controllers["arm"]
        root = self.u.agent.robot.pose.p[0].cpu().numpy()
        return (ctrl._target_pose.p[0].cpu().numpy() + root).astype(np.float64)


def _mugs_now(env, ours: bool) -> np.ndarray:
    """(3, 3) the three mugs' current positions, left to right."""
    u = env.unwrapped
    mugs = u.task.mugs if ours else (u.mug_left, u.mug_center, u.mug_right)
    return np.array([m.pose.p[0].cpu().numpy() for m in mugs], dtype=np.float64)


def _episode(env, view, seed: int, ours: bool) -> dict:
    from tfp_bench.envs import expert_rng
    from tfp_bench.envs.shell_game.expert import ShellGameExpert

    env.reset(seed=seed)
    expert = ShellGameExpert(expert_rng(seed))
    expert.reset(view)
    plan = len(expert._queue)
    placed_xy = view.unwrapped.mug_positions()[:, :2]
    mugs_down, success_step, mug_z, drift = None, None, None, None
    for t in range(1, 91):
        action = expert.act(view)
        _, _, term, trunc, info = env.step(action if ours else action[None])
        now = _mugs_now(env, ours)
        z = now[0, 2]
        if mugs_down is None and float(z) < 100:
            mugs_down = t
        if t == 10:
            mug_z = float(z)
            drift = float(np.linalg.norm(now[:, :2] - placed_xy, axis=1).max())
        if bool(np.asarray(info["success"]).reshape(-1)[0]):
            success_step = t
            break
        if bool(np.asarray(term).reshape(-1)[0]) or bool(np.asarray(trunc).reshape(-1)[0]):
            break
    return {"seed": seed, "success": success_step is not None, "success_step": success_step, "mugs_down": mugs_down, "mug_z": mug_z, "mug_drift": drift,
            "plan": plan}


def _summary(rows: list[dict]) -> dict:
    steps = [r["success_step"] for r in rows if r["success"]]
    downs = sorted({r["mugs_down"] for r in rows})
    return {"episodes": len(rows), "successes": sum(r["success"] for r in rows),
            "mean_success_step": float(np.mean(steps)) if steps else None, "mugs_down_steps": downs,
            "mug_height_at_step_10": float(np.mean([r["mug_z"] for r in rows if r["mug_z"] is not None])),
            "max_mug_drift_at_step_10": float(max(r["mug_drift"] for r in rows if r["mug_drift"] is not None))}


def compare(episodes: int) -> dict:
    import gymnasium as gym
    import mikasa_robo_suite.rl.memory_envs  # noqa: F401  (registers ShellGameTouch-v0)

    import tfp_bench  # noqa: F401

    ours = gym.make("TFP/ShellGameTouch-v0")
    dt_ours = float(ours.unwrapped.config.control_dt)
    rows_ours = [_episode(ours, ours, s, True) for s in range(episodes)]
    ours.close()
    orig = gym.make("ShellGameTouch-v0", num_envs=1, obs_mode="state", sim_backend="physx_cpu",
                    control_mode="pd_ee_target_delta_pos", reward_mode="normalized_dense")
    view = MikasaView(orig)
    rows_orig = [_episode(orig, view, s, False) for s in range(episodes)]
    orig.close()
    return {"tfp": {**_summary(rows_ours), "control_dt": dt_ours},
            "mikasa": {**_summary(rows_orig), "control_dt": view.config.control_dt},
            "rows": [rows_ours, rows_orig]}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--json", default="")
    args = p.parse_args()
    if "TFP_MIKASA_CHILD" not in os.environ:
        with tempfile.TemporaryDirectory() as tmp:
            write_mug_assets(Path(tmp) / "data")   # ManiSkill's ASSET_DIR is $MS_ASSET_DIR/data
            env = {**os.environ, "MS_ASSET_DIR": tmp, "TFP_MIKASA_CHILD": "1"}
            raise SystemExit(subprocess.call([sys.executable, __file__, *sys.argv[1:]], env=env))
    result = compare(args.episodes)
    for name in ("tfp", "mikasa"):
        s = result[name]
        print(f"{name:7s} success {s['successes']}/{s['episodes']}  mean success step {s['mean_success_step']}  "
              f"mugs down at step(s) {s['mugs_down_steps']}  mug origin z at step 10 {s['mug_height_at_step_10']:.3f} m  "
              f"largest mug drift from its placement by step 10 {s['max_mug_drift_at_step_10'] * 100:.1f} cm")
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
