"""The DART noise survey: the scripted expert's success on training seeds when its
executed arm actions carry Gaussian noise of ``sigma`` times each dimension's half-range
(``tfp_bench.harness.demo_noise``), through the executor under the task's demonstration
schedule. Each task's ``TaskSpec.demo_noise`` is the largest surveyed sigma at which the
expert still succeeds in at least 95% of the episodes: the most spread of states the
demonstrations can be given while they stay demonstrations of success.

    .venv/bin/python scripts/demo_noise_survey.py                       # the state-track memory tasks
    .venv/bin/python scripts/demo_noise_survey.py --envs TFP/OccludedIntercept-v0 --episodes 40
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import tfp_bench  # noqa: F401  (registers the ids)
from tfp_bench.core.schedules import demo_schedules
from tfp_bench.core.seeds import train_seeds
from tfp_bench.envs import task_spec
from tfp_bench.harness.executor import ExecutorConfig
from tfp_bench.harness.session import Session

ENVS = ("TFP/ObjectSwap-v2", "TFP/CountingPickPlace-v2", "TFP/OccludedIntercept-v0", "TFP/ShellGameTouch-v0")
SIGMAS = (0.0, 0.05, 0.1, 0.2, 0.3)
#: the least expert success (fraction) a demonstration noise level must keep
KEEP = 0.95


def survey(env_id: str, sigma: float, episodes: int) -> tuple[int, float]:
    """(successes, seconds) of the expert on the first ``episodes`` training seeds."""
    schedules = demo_schedules(task_spec(env_id).demo_schedule)
    sessions = [Session.build(env_id, "state", "oracle", dataclasses.replace(ExecutorConfig(), schedule=s),
                              demo_noise=sigma) for s in schedules]
    t0, wins = time.perf_counter(), 0
    for i, seed in enumerate(train_seeds(episodes)):
        wins += bool(sessions[i % len(sessions)].run_episode(seed)[0]["success"])
    for s in sessions:
        s.close()
    return wins, time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--envs", nargs="+", default=list(ENVS))
    ap.add_argument("--sigmas", nargs="+", type=float, default=list(SIGMAS))
    ap.add_argument("--episodes", type=int, default=20)
    args = ap.parse_args()
    print(f"expert successes on training seeds 0-{args.episodes - 1} per noise level (sigma, fraction of each arm "
          f"dimension's half-range); chosen: the largest sigma keeping >= {KEEP:.0%}")
    for env_id in args.envs:
        cells, chosen = [], 0.0
        for sigma in sorted(args.sigmas):
            wins, secs = survey(env_id, sigma, args.episodes)
            cells.append(f"{sigma:g}: {wins}/{args.episodes}")
            if wins >= KEEP * args.episodes:
                chosen = max(chosen, sigma)
            print(f"  {env_id} sigma {sigma:g}: {wins}/{args.episodes} ({secs:.0f} s)", flush=True)
        print(f"{env_id}: {', '.join(cells)} -> {chosen:g} (registered: {task_spec(env_id).demo_noise:g})", flush=True)


if __name__ == "__main__":
    main()
