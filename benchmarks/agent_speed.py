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
import resource
import time

import torch

from tfp_bench.agents.configs import AGENT_NAMES, config_for
from tfp_bench.agents.model import MemoryPolicy

OBS_DIM, VOCAB = 7 + 16 + 12, 12


def latency(agent: str, batch: int, repeats: int) -> float:
    torch.manual_seed(0)
    p = MemoryPolicy(config_for(agent), OBS_DIM, VOCAB).eval()
    obs, tok = torch.randn(batch, OBS_DIM), torch.randint(1, VOCAB, (batch, 6))
    h, dt, init = p.initial_state(batch), torch.full((batch, 1), 0.5), torch.zeros(batch, 1, dtype=torch.bool)
    g = torch.Generator().manual_seed(0)
    with torch.no_grad():
        for _ in range(10):
            x = p.encode(obs, tok)
            h = p.step_memory(x, h, dt, init)
            p.sample(x, h, g)
        t0 = time.perf_counter()
        for _ in range(repeats):
            x = p.encode(obs, tok)
            h = p.step_memory(x, h, dt, init)
            p.sample(x, h, g)
    return (time.perf_counter() - t0) / repeats


def train_throughput(mode: str, b: int, k: int, steps: int) -> tuple[float, float]:
    """(chunks/s, peak RSS growth in MiB) for a few optimiser steps."""
    torch.manual_seed(0)
    p = MemoryPolicy(config_for("tfp"), OBS_DIM, VOCAB)
    opt = torch.optim.AdamW(p.parameters(), lr=1e-4)
    g = torch.Generator().manual_seed(0)
    t_ep = 48
    if mode == "eatb":
        shape = (b, k)
    else:
        shape = (max(1, b * k // t_ep), t_ep)
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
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
    rss = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - rss0) / 1024
    return steps * shape[0] * shape[1] / dt, rss


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=200)
    ap.add_argument("--train-steps", type=int, default=30)
    args = ap.parse_args()
    for batch in (1, 32):
        lat = {a: latency(a, batch, args.repeats) for a in AGENT_NAMES}
        base = lat["reactive"]
        print(f"batch {batch:2d}: " + "  ".join(f"{a} {1000 * v:.2f} ms ({v / base:.2f}x)" for a, v in lat.items()))
    print("target: tfp <= 1.10x reactive")
    # full-episode first: its peak memory is the larger, so the RSS high-water mark is fair to it
    full = train_throughput("full-episode", 32, 8, args.train_steps)
    eatb = train_throughput("eatb", 32, 8, args.train_steps)
    print(f"training at B*K = 256 chunks/step: EATB {eatb[0]:.0f} chunks/s vs full-episode {full[0]:.0f} chunks/s "
          f"({eatb[0] / full[0]:.2f}x); peak RSS growth full-episode {full[1]:.0f} MiB, EATB {eatb[1]:.0f} MiB "
          "(EATB's is measured after full-episode's high-water mark, so 0 means 'no more than it')")


if __name__ == "__main__":
    main()
