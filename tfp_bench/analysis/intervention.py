"""Same-observation hidden-state intervention (the paper's second mechanistic analysis):
does the decoder's chunk depend on the belief?

From one recorded rollout (``--record-memory``) take L = 25 consecutive queries, fix the
observation of one of them (encoded features x and state, default the middle one), and
decode a chunk from each of the L beliefs h_t with the same flow noise. Over the
L (L - 1) / 2 = 300 pairs, the distance of two chunks is the per-step L2 distance,
mean over the H steps of ||a_i[s] - a_j[s]||_2, in the env's action units. For scale the
result also gives the same distance for the L - 1 adjacent pairs (t, t + 1) and the L2
distance between adjacent beliefs themselves.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import torch

from tfp_bench.harness.memory_trace import Trace


@dataclass(frozen=True)
class InterventionConfig:
    """Attributes: timesteps L, start the first query of the L (None: centred in the
    rollout), fixed the query whose observation is fixed (None: the middle of the L),
    noise_seed of the shared flow noise, noise_scale of it (1: a draw of the learned
    distribution; 0: its mean)."""

    timesteps: int = 25
    start: int | None = None
    fixed: int | None = None
    noise_seed: int = 0
    noise_scale: float = 1.0

    def __post_init__(self) -> None:
        if self.timesteps < 2:
            raise ValueError(f"InterventionConfig.timesteps must be >= 2, got {self.timesteps}")
        if not 0.0 <= self.noise_scale < float("inf"):
            raise ValueError(f"InterventionConfig.noise_scale must be a finite number >= 0, got {self.noise_scale}")


def chunk_distance(a: torch.Tensor, b: torch.Tensor) -> float:
    """Per-step L2 distance of two chunks (H, Da): mean over steps of ||a[s] - b[s]||_2."""
    return float(torch.linalg.vector_norm(a - b, dim=-1).mean())


@torch.no_grad()
def decode_with(policy, x: torch.Tensor, state: torch.Tensor, hs: torch.Tensor, cfg: InterventionConfig) -> torch.Tensor:
    """Chunks (L, H, Da) decoded from one observation (x (Dx,), state (Ds,)) and each belief
    of hs (L, Dh), every one from the same noise."""
    out = []
    ref = policy.action_reference(state[None])
    for h in hs:
        gen = torch.Generator().manual_seed(cfg.noise_seed)
        out.append(policy.sample(x[None], h[None], gen, ref=ref, noise_scale=cfg.noise_scale)[0])
    return torch.stack(out)


def _summary(values: list[float]) -> dict[str, float]:
    v = np.asarray(values, dtype=np.float64)
    return {"mean": float(v.mean()), "median": float(np.median(v)), "max": float(v.max()), "n": int(len(v))}


def analyze_intervention(policy, trace: Trace, cfg: InterventionConfig = InterventionConfig()) -> dict[str, Any]:
    """The intervention on one rollout's trace with the policy that produced it
    (a ``MemoryPolicy``); a JSON-ready dict. ValueError when the trace is too short or
    lacks the belief or the observation features."""
    for key in ("h", "x", "state"):
        if trace.get(key) is None:
            raise ValueError(f"the trace of seed {trace.seed} has no {key!r}: a learned agent with a memory, evaluated "
                             "with --record-memory, is needed")
    t, n = trace.queries, cfg.timesteps
    if t < n:
        raise ValueError(f"the rollout of seed {trace.seed} has {t} queries, fewer than the {n} timesteps asked for")
    start = (t - n) // 2 if cfg.start is None else cfg.start
    if not 0 <= start <= t - n:
        raise ValueError(f"start must be in [0, {t - n}] for {n} timesteps of a {t}-query rollout, got {start}")
    fixed = start + n // 2 if cfg.fixed is None else cfg.fixed
    if not 0 <= fixed < t:
        raise ValueError(f"fixed must be a query of the rollout, in [0, {t - 1}], got {fixed}")
    hs = torch.as_tensor(trace.get("h")[start:start + n])
    x = torch.as_tensor(trace.get("x")[fixed])
    state = torch.as_tensor(trace.get("state")[fixed])
    chunks = decode_with(policy, x, state, hs, cfg)
    pairs = [chunk_distance(chunks[i], chunks[j]) for i in range(n) for j in range(i + 1, n)]
    adjacent = [chunk_distance(chunks[i], chunks[i + 1]) for i in range(n - 1)]
    belief_steps = [float(torch.linalg.vector_norm(hs[i + 1] - hs[i])) for i in range(n - 1)]
    return {"config": asdict(cfg), "seed": trace.seed, "success": trace.success, "queries": t,
            "start": start, "fixed": fixed, "pairs": _summary(pairs), "adjacent_pairs": _summary(adjacent),
            "adjacent_belief_l2": _summary(belief_steps),
            "matrix": [[chunk_distance(chunks[i], chunks[j]) for j in range(n)] for i in range(n)]}
