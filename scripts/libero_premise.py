"""The premise survey of the LIBERO suites: for every task and stored init state, whether
the episode starts the task LIBERO describes (its object-object initial relations hold and
every object is at rest after the wait), with the start fixes (the default) and without
them (LIBERO's plain 10 wait steps). Prints one line per task and a summary.

    .venv/bin/python scripts/libero_premise.py                 # all 4 suites x 10 tasks x 50 init states
    .venv/bin/python scripts/libero_premise.py --suites spatial --init-states 5
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym

import tfp_bench  # noqa: F401  (registers the ids)
from tfp_bench.envs.libero.premise import check_premise
from tfp_bench.envs.libero.suites import INIT_STATES_PER_TASK, SUITES, TASKS_PER_SUITE
from tfp_bench.core.seeds import TEST_SEED_START

IDS = {"spatial": "TFP/LIBERO-Spatial-v0", "object": "TFP/LIBERO-Object-v0", "goal": "TFP/LIBERO-Goal-v0",
       "long": "TFP/LIBERO-Long-v0"}


def survey(suite: str, task: int, init_states: int, fixes: bool) -> tuple[int, list[str], int]:
    """(starts whose premise holds, distinct failures, most extra settle steps) of one task."""
    env = gym.make(IDS[suite], task_id=task, fixes=fixes).unwrapped
    good, why, settle = 0, set(), 0
    try:
        for k in range(init_states):
            env.reset(seed=TEST_SEED_START + k)
            p = check_premise(env)
            good += p.holds
            why.update(f"not {' '.join(r)}" for r in p.failed_relations)
            why.update(f"{n} moving" for n in p.moving)
            settle = max(settle, env.settle_steps)
    finally:
        env.close()
    return good, sorted(why), settle


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--suites", nargs="+", default=list(SUITES), choices=list(SUITES))
    ap.add_argument("--init-states", type=int, default=INIT_STATES_PER_TASK)
    args = ap.parse_args()
    t0 = time.time()
    totals = {True: [0, 0], False: [0, 0]}
    print(f"premise survey: {args.init_states} init states per task; 'fixed' = with the start fixes, "
          f"'plain' = LIBERO's 10 wait steps")
    for suite in args.suites:
        for task in range(TASKS_PER_SUITE):
            line = [f"{suite:8s} task {task}:"]
            for fixes in (True, False):
                good, why, settle = survey(suite, task, args.init_states, fixes)
                totals[fixes][0] += good
                totals[fixes][1] += args.init_states
                label = "fixed" if fixes else "plain"
                extra = f", up to {settle} extra settle steps" if fixes and settle else ""
                line.append(f"{label} {good}/{args.init_states}{extra}" + (f" ({'; '.join(why)})" if why else ""))
            print(" ".join(line[:1]) + " " + " | ".join(line[1:]), flush=True)
    for fixes in (True, False):
        good, n = totals[fixes]
        print(f"{'fixed' if fixes else 'plain'}: premise holds in {good}/{n} starts")
    print(f"({time.time() - t0:.0f} s)")


if __name__ == "__main__":
    main()
