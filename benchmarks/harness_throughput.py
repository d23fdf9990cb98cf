"""Executor overhead and evaluation parallelism, each measured in one run.

    .venv/bin/python benchmarks/harness_throughput.py [--episodes 6] [--eval-episodes 100]

1. Episodes/s stepping the env directly vs through the ``full``-schedule ChunkExecutor
   vs through the harness evaluation runs (``Session.run_episode``: executor, agent
   module, the episode's TensorDict) vs through TorchRL's own ``rollout`` of the same
   env and module (GymWrapper + InitTracker), all replaying the same recorded expert
   actions (target: harness overhead <= 5%). Each is timed ``--repeats`` times,
   interleaved, and the best of each kept, so a burst on the shared cores does not
   land on one of them.
2. Evaluation episodes/s of the oracle with 2 workers vs 1 on the state track
   (target >= 1.6x on 2 cores). The cores are shared and noisy: read the ratios.
"""

from __future__ import annotations

import argparse
import tempfile
import time

import tfp_bench  # noqa: F401  (first: headless GL backend)

import gymnasium as gym
import numpy as np

from tfp_bench.agents.base import Agent
from tfp_bench.core.seeds import EpisodeRng
from tfp_bench.envs import expert_rng, make_expert
from tfp_bench.harness.evaluation import EvalConfig, evaluate
from tfp_bench.harness.executor import ChunkExecutor, ExecutorConfig
from tfp_bench.harness.session import AgentPolicy, Session, make_env

ENV = "TFP/ObjectSwap-v0"
H = 10


def record_actions(seed: int) -> np.ndarray:
    env = gym.make(ENV)
    env.reset(seed=seed)
    ex = make_expert(ENV, expert_rng(seed))
    ex.reset(env)
    acts = np.stack([ex.act(env) for _ in range(env.spec.max_episode_steps)])
    env.close()
    return acts


class Replay(Agent):
    name = "replay"

    def __init__(self, actions):
        self.actions, self.i = actions, 0

    def reset(self, rng):
        self.i = 0

    def act(self, obs, dt, instruction):
        c = self.actions[self.i:self.i + H]
        self.i += H
        return c


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=6)
    p.add_argument("--repeats", type=int, default=3, help="interleaved timings of each path; the best is kept")
    p.add_argument("--eval-episodes", type=int, default=0,
                   help="episodes of the 1- vs 2-worker evaluation (default 2 x --episodes; the target is set on 100)")
    args = p.parse_args()
    seeds = list(range(args.episodes))
    acts = {s: record_actions(s) for s in seeds}

    env = gym.make(ENV)
    chunked = ChunkExecutor(gym.make(ENV), ExecutorConfig(schedule="full", horizon=H))
    tenv, inner = make_env(ENV, "state", ExecutorConfig(schedule="full", horizon=H))
    replay = Replay(None)
    policy = AgentPolicy(replay, [k for k in inner.observation_space.spaces if k != "dt"], H, 7)
    session = Session(tenv, inner, replay, policy, ENV, "state")

    def direct() -> None:
        for s in seeds:
            env.reset(seed=s)
            for a in acts[s]:
                env.step(a)

    def executor() -> None:
        for s in seeds:
            chunked.reset(seed=s)
            for i in range(0, len(acts[s]), H):
                chunked.step(acts[s][i:i + H])

    def harness() -> None:
        for s in seeds:
            replay.actions = acts[s]
            session.run_episode(s)

    def torchrl_rollout() -> None:
        for s in seeds:
            replay.actions = acts[s]
            policy.episode_rng = EpisodeRng.of_episode(s)
            td = tenv.reset(seed=s)
            tenv.rollout(1000, policy=policy, auto_reset=False, tensordict=td, break_when_any_done=True)

    paths = {"direct": direct, "executor": executor, "harness": harness, "torchrl-rollout": torchrl_rollout}
    best = {name: float("inf") for name in paths}
    for _ in range(args.repeats):
        for name, fn in paths.items():
            t0 = time.perf_counter()
            fn()
            best[name] = min(best[name], time.perf_counter() - t0)
    rate = {name: len(seeds) / t for name, t in best.items()}
    print("episodes/s  " + "  ".join(f"{name} {r:.2f}" for name, r in rate.items()))
    print("overhead    " + "   ".join(f"{name} {100 * (rate['direct'] / rate[name] - 1):+.1f}%"
                                      for name in ("executor", "harness", "torchrl-rollout"))
          + "   (target: harness <= 5%)")

    n = args.eval_episodes or max(4, 2 * args.episodes)
    rates = {}
    for workers in (1, 2):
        with tempfile.TemporaryDirectory() as d:
            t0 = time.perf_counter()
            evaluate(EvalConfig(env_id=ENV, agent="oracle", episodes=n, workers=workers), d)
            rates[workers] = n / (time.perf_counter() - t0)
    print(f"evaluation of {n} episodes  1 worker {rates[1]:.2f} ep/s   2 workers {rates[2]:.2f} ep/s   "
          f"speed-up {rates[2] / rates[1]:.2f}x (target >= 1.6x; includes worker start-up)")


if __name__ == "__main__":
    main()
