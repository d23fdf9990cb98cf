"""The batched GPU path, measured where a CUDA device is present (these machines have
none: without one it says so and measures nothing).

    .venv/bin/python benchmarks/gpu_throughput.py [--num-envs 64,256,1024] [--steps 200]

1. TFP-ShellGameTouch-v0 (the ManiSkill task behind TFP/ShellGameTouch-v0), state
   observations, zero actions, ``physx_cuda`` at each ``--num-envs``: env steps/s
   (num_envs x steps / seconds, after a warm-up), against one ``physx_cpu`` env in the
   same run.
2. Training chunks/s of the ``tfp`` policy (EATB, default batch) on CUDA against the
   CPU, on 20 ObjectSwap-v1 demonstrations (state track) and, with ``--rgb``, 5 on the
   rgb track.

``--sim-backend physx_cpu --num-envs 1 --device cpu`` runs the same code on a CPU-only
machine (a check of the script, not a measurement of the GPU path).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import gymnasium as gym
import torch

import tfp_bench  # noqa: F401  (registers the envs)


def env_steps_per_s(num_envs: int, steps: int, backend: str) -> float:
    import tfp_bench.envs.shell_game.task as task

    env = gym.make(task.MANISKILL_ID, num_envs=num_envs, sim_backend=backend, obs_mode="state_dict")
    try:
        env.reset(seed=0)
        u = env.unwrapped
        action = torch.zeros((num_envs, *env.action_space.shape[-1:]), device=u.device)
        for _ in range(10):  # warm-up
            env.step(action)
        if u.device.type == "cuda":
            torch.cuda.synchronize()
        t = time.perf_counter()
        for _ in range(steps):
            env.step(action)
        if u.device.type == "cuda":
            torch.cuda.synchronize()
        return num_envs * steps / (time.perf_counter() - t)
    finally:
        env.close()


def train_chunks_per_s(dataset: Path, device: str, steps: int, out: Path) -> float:
    from tfp_bench.training.train import TrainConfig, train

    ck = torch.load(train(dataset, "tfp", out, TrainConfig(steps=steps, log_every=steps), device=device),
                    weights_only=True)
    return float(ck["log"][-1]["chunks_per_s"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--num-envs", default="64,256,1024")
    ap.add_argument("--steps", type=int, default=200, help="env steps timed per setting")
    ap.add_argument("--train-steps", type=int, default=100, help="optimiser steps timed per device")
    ap.add_argument("--sim-backend", default="physx_cuda")
    ap.add_argument("--device", default="cuda", help="training device compared with the CPU")
    ap.add_argument("--rgb", action="store_true", help="also time training on the rgb track")
    args = ap.parse_args()
    if (args.sim_backend == "physx_cuda" or args.device.startswith("cuda")) and not torch.cuda.is_available():
        print(f"no CUDA device (torch {torch.__version__} sees none): nothing measured; "
              "--sim-backend physx_cpu --num-envs 1 --device cpu checks the script on a CPU")
        return
    cpu_rate = env_steps_per_s(1, args.steps, "physx_cpu")
    print(f"TFP-ShellGameTouch-v0, state, zero actions: 1 env on physx_cpu {cpu_rate:.0f} steps/s")
    print("| num_envs | backend | env steps/s | x one CPU env |\n|---|---|---|---|")
    for n in (int(v) for v in args.num_envs.split(",")):
        rate = env_steps_per_s(n, args.steps, args.sim_backend)
        print(f"| {n} | {args.sim_backend} | {rate:.0f} | {rate / cpu_rate:.1f} |")
    from tfp_bench.training.dataset import collect

    tmp = Path(tempfile.mkdtemp())
    tracks = [("state", 20)] + ([("rgb", 5)] if args.rgb else [])
    print("| track | device | training chunks/s | x CPU |\n|---|---|---|---|")
    for track, n in tracks:
        collect("TFP/ObjectSwap-v1", n, tmp / track, track=track)
        cpu = train_chunks_per_s(tmp / track, "cpu", args.train_steps, tmp / f"{track}-cpu.pt")
        print(f"| {track} | cpu | {cpu:.0f} | 1.0 |")
        if args.device != "cpu":
            dev = train_chunks_per_s(tmp / track, args.device, args.train_steps, tmp / f"{track}-dev.pt")
            print(f"| {track} | {args.device} | {dev:.0f} | {dev / cpu:.1f} |")


if __name__ == "__main__":
    main()
