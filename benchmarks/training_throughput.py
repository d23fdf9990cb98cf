"""Training throughput on the CPU: tfp-bench's EATB training loop (``tfp_bench.training.train.train``)
against a bare PyTorch loop of the same model, batch size and optimiser (the limit:
one fixed batch, pre-indexed, no sampling, no logging), in chunks per second, measured
in one run, interleaved, per thread count.

    .venv/bin/python benchmarks/training_throughput.py --steps 60 --repeats 3 --threads 1,2

Target: ours / bare >= 0.9. Both count the chunks that carry loss; the bare loop's one
batch is the sampler's first, where every row is valid, while EATB's later batches pad
the rows of episodes that end inside the K-chunk window. The script also prints that
padding share (measured by running the sampler alone for the same number of batches) and
the ratio per computed row, which is what the loop's own overhead costs. ``--compile`` also times the bare loop with the decoder under
``torch.compile`` (the C++ backend; its compile time is reported apart).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import torch

from tfp_bench.agents.configs import config_for
from tfp_bench.agents.model import MemoryPolicy
from tfp_bench.training.dataset import collect
from tfp_bench.training.train import Demos, EATBSampler, TrainConfig, _normalise, env_policy_defaults, train


def ours(dataset: Path, agent: str, steps: int, out: Path) -> float:
    """Chunks/s of ``train`` over ``steps`` optimiser steps (its own loop timer)."""
    ck = torch.load(train(dataset, agent, out, TrainConfig(steps=steps, log_every=steps)), weights_only=True)
    return float(ck["log"][-1]["chunks_per_s"])


def bare(dataset: Path, agent: str, steps: int, compile_decoder: bool = False) -> tuple[float, float]:
    """Chunks/s of the bare loop (and the seconds spent compiling, when asked)."""
    cfg = TrainConfig()
    demos = Demos(dataset, config_for(agent).max_tokens)
    pcfg = config_for(agent, **env_policy_defaults(demos.meta["env_id"], demos.chunk.shape[-1]))
    torch.manual_seed(0)
    policy = MemoryPolicy(pcfg, demos.obs.shape[1], len(demos.vocab), len(demos.camera_keys))
    _normalise(policy, demos)
    gen = torch.Generator().manual_seed(0)
    idx, valid = EATBSampler(demos, cfg.batch_episodes, cfg.unroll, pcfg.d_h, gen).batch()
    b, k = idx.shape
    flat = idx.reshape(-1)
    obs, tokens, chunk = demos.obs[flat], demos.tokens[flat], demos.chunk[flat]
    dt, is_init, weight = demos.dt[idx], demos.is_init[idx], valid.reshape(-1).float()
    ref = policy.action_reference(obs)
    h0 = torch.zeros(b, pcfg.d_h)
    opt = torch.optim.AdamW(policy.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    compile_s = 0.0
    if compile_decoder:
        policy.decoder = torch.compile(policy.decoder)

    def step() -> None:
        x = policy.encode(obs, tokens).view(b, k, -1)
        hs, _ = policy.unroll(x, h0, dt, is_init, valid)
        loss = policy.flow_loss(x.reshape(b * k, -1), hs.reshape(b * k, -1), chunk, gen, weight=weight, ref=ref)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(policy.parameters(), cfg.grad_clip)
        opt.step()

    if compile_decoder:
        t = time.perf_counter()
        step()
        compile_s = time.perf_counter() - t
    step()  # warm-up
    t = time.perf_counter()
    for _ in range(steps):
        step()
    return int(valid.sum()) * steps / (time.perf_counter() - t), compile_s


def padding_share(dataset: Path, agent: str, steps: int) -> float:
    """Share of the B*K rows EATB computes that are padding, over ``steps`` batches of a
    sampler seeded like training's (its own generator, so an estimate of the same size)."""
    cfg = TrainConfig()
    demos = Demos(dataset, config_for(agent).max_tokens)
    sampler = EATBSampler(demos, cfg.batch_episodes, cfg.unroll, 1, torch.Generator().manual_seed(cfg.seed))
    valid = 0
    for _ in range(steps):
        valid += int(sampler.batch()[1].sum())
        sampler.advance(torch.zeros(cfg.batch_episodes, 1))
    return 1.0 - valid / (steps * cfg.batch_episodes * cfg.unroll)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dataset", default="", help="a collected dataset (default: 20 ObjectSwap-v1 demos, collected)")
    ap.add_argument("--agent", default="tfp")
    ap.add_argument("--steps", type=int, default=60)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", default="1,2")
    ap.add_argument("--compile", action="store_true")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp())
    dataset = Path(args.dataset) if args.dataset else collect("TFP/ObjectSwap-v1", 20, tmp / "demos") and tmp / "demos"
    print(f"{args.agent}, dataset {dataset}, {args.steps} steps x {args.repeats} repeats, batch "
          f"{TrainConfig().batch_episodes} episodes x {TrainConfig().unroll} chunks")
    pad = padding_share(dataset, args.agent, args.steps)
    print("| threads | ours (chunks/s) | bare (chunks/s) | ours / bare | EATB padding | ours / bare per computed row |\n"
          "|---|---|---|---|---|---|")
    for n in (int(v) for v in args.threads.split(",")):
        torch.set_num_threads(n)
        a, b = [], []
        for r in range(args.repeats):  # interleaved, so both see the same load
            a.append(ours(dataset, args.agent, args.steps, tmp / f"ck{r}.pt"))
            b.append(bare(dataset, args.agent, args.steps)[0])
        ma, mb = sorted(a)[len(a) // 2], sorted(b)[len(b) // 2]
        print(f"| {n} | {ma:.0f} | {mb:.0f} | {ma / mb:.2f} | {pad:.1%} | {ma / mb / (1 - pad):.2f} |")
    if args.compile:
        torch.set_num_threads(1)
        try:
            rate, secs = bare(dataset, args.agent, args.steps, compile_decoder=True)
            plain = bare(dataset, args.agent, args.steps)[0]
            print(f"torch.compile (decoder, 1 thread): bare {rate:.0f} chunks/s against {plain:.0f} uncompiled "
                  f"({rate / plain:.2f}x), compile {secs:.0f} s")
        except Exception as exc:  # noqa: BLE001  (report why compile is unavailable, do not fail the benchmark)
            print(f"torch.compile failed: {type(exc).__name__}: {str(exc)[:300]}")


if __name__ == "__main__":
    main()
