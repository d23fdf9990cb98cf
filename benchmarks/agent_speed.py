"""Memory-agent speed, measured in one run.

    .venv/bin/python benchmarks/agent_speed.py [--repeats 200]

1. Inference latency per query (encoder + memory step + 10 Euler flow steps) for every
   agent at batch 1 and batch 32, as a ratio to ``reactive`` (target: tfp <= 1.10x).
2. EATB training throughput (chunks/s) and peak memory vs full-episode backpropagation
   at the same number of chunks per step (B*K), on a synthetic episode layout of the
   ObjectSwap demos' size (48 queries per episode).
The cores are shared and noisy: read the ratios.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import resource
import time

import torch

from tfp_bench.agents.configs import AGENT_NAMES, config_for
from tfp_bench.agents.model import MemoryPolicy

OBS_DIM, VOCAB = 7 + 16 + 12, 12


def latencies(batch: int, repeats: int, rounds: int = 5) -> dict[str, float]:
    """Median seconds per query per agent; agents are timed round-robin in ``rounds``
    rounds so that load changes on the shared cores hit every agent alike."""
    torch.manual_seed(0)
    models = {a: MemoryPolicy(config_for(a), OBS_DIM, VOCAB).eval() for a in AGENT_NAMES}
    obs, tok = torch.randn(batch, OBS_DIM), torch.randint(1, VOCAB, (batch, 6))
    dt, init = torch.full((batch, 1), 0.5), torch.zeros(batch, 1, dtype=torch.bool)
    g = torch.Generator().manual_seed(0)
    times: dict[str, list[float]] = {a: [] for a in AGENT_NAMES}

    def query(p, h):
        x = p.encode(obs, tok)
        h = p.step_memory(x, h, dt, init)
        p.sample(x, h, g)
        return h

    with torch.no_grad():
        states = {a: p.initial_state(batch) for a, p in models.items()}
        for a, p in models.items():  # warm-up
            for _ in range(5):
                states[a] = query(p, states[a])
        for _ in range(rounds):
            for a, p in models.items():
                t0 = time.perf_counter()
                for _ in range(max(1, repeats // rounds)):
                    states[a] = query(p, states[a])
                times[a].append((time.perf_counter() - t0) / max(1, repeats // rounds))
    return {a: sorted(v)[len(v) // 2] for a, v in times.items()}


def train_throughput(mode: str, b: int, k: int, steps: int) -> tuple[float, float]:
    """(chunks/s, this process's peak RSS in MiB) for a few optimiser steps; run it in a
    fresh process per mode so the peaks are comparable."""
    torch.manual_seed(0)
    p = MemoryPolicy(config_for("tfp"), OBS_DIM, VOCAB)
    opt = torch.optim.AdamW(p.parameters(), lr=1e-4)
    g = torch.Generator().manual_seed(0)
    t_ep = 48
    if mode == "eatb":
        shape = (b, k)
    else:
        shape = (max(1, b * k // t_ep), t_ep)
    t0 = time.perf_counter()
    for _ in range(steps):
        bb, tt = shape
        x = p.encode(torch.randn(bb * tt, OBS_DIM), torch.randint(1, VOCAB, (bb * tt, 6))).view(bb, tt, -1)
        h, hs = torch.zeros(bb, 256), []
        for j in range(tt):
            h = p.step_memory(x[:, j], h, torch.full((bb, 1), 0.5), torch.zeros(bb, 1, dtype=torch.bool))
            hs.append(h)
        loss = p.flow_loss(x.reshape(bb * tt, -1), torch.stack(hs, 1).reshape(bb * tt, -1),
                           torch.randn(bb * tt, 10, 7), g)
        opt.zero_grad()
        loss.backward()
        opt.step()
    dt = time.perf_counter() - t0
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return steps * shape[0] * shape[1] / dt, rss


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=200)
    ap.add_argument("--train-steps", type=int, default=30)
    args = ap.parse_args()
    torch.set_num_threads(1)
    for batch in (1, 32):
        lat = latencies(batch, args.repeats)
        base = lat["reactive"]
        print(f"batch {batch:2d}: " + "  ".join(f"{a} {1000 * v:.2f} ms ({v / base:.2f}x)" for a, v in lat.items()))
    print("target: tfp <= 1.10x reactive")
    ctx = mp.get_context("spawn")
    with ctx.Pool(1) as pool:  # one fresh process per mode: comparable peak memory
        full = pool.apply(train_throughput, ("full-episode", 32, 8, args.train_steps))
    with ctx.Pool(1) as pool:
        eatb = pool.apply(train_throughput, ("eatb", 32, 8, args.train_steps))
    print(f"training at B*K = 256 chunks/step: EATB {eatb[0]:.0f} chunks/s vs full-episode {full[0]:.0f} chunks/s "
          f"({eatb[0] / full[0]:.2f}x); peak RSS EATB {eatb[1]:.0f} MiB vs full-episode {full[1]:.0f} MiB "
          f"({eatb[1] / full[1]:.2f}x)")


if __name__ == "__main__":
    main()
