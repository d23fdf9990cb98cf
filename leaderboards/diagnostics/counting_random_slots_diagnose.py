"""Where a learned agent fails on the old CountingPickPlace layout (run at commit 136f044).

Replays test episodes through the harness and prints, per episode: N, M, blocks in the
bin at the end, grasps and drops (from the env's privileged events), and at the first
gripper close the TCP's xy distance to the nearest block and to the nearest midpoint of
two blocks (policy averaging between two demonstrated targets lands near a midpoint).

    git checkout 136f044 && OMP_NUM_THREADS=1 .venv/bin/python \
        leaderboards/diagnostics/counting_random_slots_diagnose.py tfp CHECKPOINT 24
"""

from __future__ import annotations

import collections
import sys

import numpy as np
import torch

import tfp_bench  # noqa: F401  (registers the envs)
from tfp_bench.harness.executor import ExecutorConfig
from tfp_bench.harness.session import Session
from tfp_bench.core.seeds import test_seeds


def main(agent: str, checkpoint: str, n: int) -> None:
    torch.set_num_threads(1)
    session = Session.build("TFP/CountingPickPlace-v0", "state", agent, ExecutorConfig(), {"checkpoint": checkpoint})
    env = session.chunked.env.unwrapped
    step_hook = env._after_step
    events: list[str] = []
    first_close: dict[str, tuple[float, float]] = {}

    def watched() -> None:  # the env's own per-step bookkeeping, plus a record of it
        step_hook()
        events.extend(env._events)
        if "d" not in first_close and env.finger_opening < 0.02:
            tcp = env.data.site_xpos[env.model.site("tcp").id][:2]
            xy = np.array([env.data.xpos[env._bid(b)][:2] for b in env.supply_blocks()])
            mids = [(xy[i] + xy[j]) / 2 for i in range(len(xy)) for j in range(i + 1, len(xy))]
            first_close["d"] = (float(np.linalg.norm(xy - tcp, axis=1).min()),
                                float(min(np.linalg.norm(m - tcp) for m in mids)) if mids else float("nan"))

    env._after_step = watched
    for seed in test_seeds(n):
        events.clear()
        first_close.clear()
        record, _ = session.run_episode(seed)
        kinds = collections.Counter(e.split(":")[0] for e in events)
        near, mid = first_close.get("d", (float("nan"), float("nan")))
        print(f"seed {seed} N={env.n_target} M={env.n_supply} in_bin={env.stage} grasps={kinds['grasp']} "
              f"drops={kinds['place']} first_close: nearest block {near:.3f} m, nearest midpoint {mid:.3f} m "
              f"-> {'success' if record['success'] else record['failure_tag']}")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], int(sys.argv[3]))
