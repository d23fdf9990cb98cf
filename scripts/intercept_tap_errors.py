"""When learned agents tap on TFP/OccludedIntercept-v0: the signed tap error (tap time minus
the puck's pass time, from the env's privileged ``info``) per agent and schedule, on
held-out development seeds (7,000,000 + i: neither training nor test seeds).

    .venv/bin/python scripts/intercept_tap_errors.py --agents tfp,tfp-no-dt --schedules full,random

Prints, per agent and schedule: successes, episodes without a tap, taps more than 0.2 s
early or late, the median signed error and the mean absolute error. A dt-blind memory
under a schedule whose mean interval is below the nominal 0.5 s counts time too fast and
taps early; one that reads dt has no such bias, whatever its spread.
"""

from __future__ import annotations

import argparse
import math
import statistics

import torch

import tfp_bench  # noqa: F401  (registers the envs)
from tfp_bench.envs.occluded_intercept import InterceptTiming
from tfp_bench.harness.executor import ExecutorConfig
from tfp_bench.harness.session import Session

DEV_SEED0 = 7_000_000
WINDOW_S = InterceptTiming().window  # the default task's tap window half-width (s)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--agents", default="tfp,tfp-no-dt")
    p.add_argument("--schedules", default="full,random")
    p.add_argument("--episodes", type=int, default=60)
    p.add_argument("--budget", default="standard")
    p.add_argument("--train-seed", type=int, default=0)
    p.add_argument("--checkpoint-dir", default="checkpoints")
    a = p.parse_args()
    torch.set_num_threads(1)
    for agent in a.agents.split(","):
        for schedule in a.schedules.split(","):
            session = Session.build("TFP/OccludedIntercept-v0", "state", agent, ExecutorConfig(schedule=schedule),
                                    {"budget": a.budget, "train_seed": a.train_seed,
                                     "checkpoint_dir": a.checkpoint_dir})
            errors, untapped, successes = [], 0, 0
            for k in range(a.episodes):
                record, _ = session.run_episode(DEV_SEED0 + k)
                successes += record["success"]
                err = session.chunked.last_info.get("tap_error")
                if err is None or math.isnan(float(err)):
                    untapped += 1
                else:
                    errors.append(float(err))
            session.close()
            early, late = sum(e < -WINDOW_S for e in errors), sum(e > WINDOW_S for e in errors)
            median = statistics.median(errors) if errors else math.nan
            spread = statistics.mean(abs(e) for e in errors) if errors else math.nan
            print(f"{agent} {schedule}: {successes}/{a.episodes} on time, {untapped} without a tap, "
                  f"{early} early, {late} late; median error {median:+.3f} s, mean |error| {spread:.3f} s",
                  flush=True)


if __name__ == "__main__":
    main()
