"""Imitation training of the memory agents on collected demonstrations.

Modes (``TrainConfig.mode``):
  - ``eatb`` (Episode-Aware Temporal Batching, the paper's): B active episodes, each
    unrolled K consecutive chunks from its stored, detached hidden state (zero at the
    episode start, reset only at episode boundaries); the loss is the mean flow-matching
    loss over the B*K chunks; the final state is written back detached; finished
    episodes are replaced by new ones.
  - ``shuffled``: B*K independent chunks, each from a zero state (no memory continuity).
  - ``full-episode``: whole episodes from a zero state with backpropagation through all
    their queries (about B*K chunks per step).
Seeded and deterministic on CPU (one CPU ``torch.Generator`` drives sampling and noise).
The model trains on ``device`` (``auto``: CUDA when present); the data stays on the CPU
and each step's rows are moved over, so the random streams do not depend on the device
(GPU arithmetic is not bit-identical to CPU arithmetic, and the checkpoint records which
device trained it).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import torch

from tfp_bench.agents.checkpoint import claim_checkpoint, save_checkpoint
from tfp_bench.agents.configs import PolicyConfig, config_for
from tfp_bench.agents.features import CAMERA_KEYS, STATE_KEYS, build_vocab, flatten_state, tokenize
from tfp_bench.agents.model import MemoryPolicy
from tfp_bench.envs import task_spec
from tfp_bench.training.augment import random_shift
from tfp_bench.training.config import TrainConfig
from tfp_bench.training.dataset import load_dataset


class Demos:
    """A dataset as flat training tensors plus episode boundaries."""

    def __init__(self, path: str | Path, max_tokens: int) -> None:
        data, meta = load_dataset(path)
        self.meta = meta
        keys = set(data.keys())
        self.state_keys = [k for k in STATE_KEYS if k in keys]
        self.camera_keys = [k for k in CAMERA_KEYS if k in keys]
        n = data.batch_size[0]
        self.obs = torch.as_tensor(flatten_state({k: data.get(k).numpy() for k in self.state_keys},
                                                 self.state_keys, batch_dims=1))
        self.images = [data.get(k) for k in self.camera_keys]
        self.vocab = build_vocab(meta["instructions"])
        toks = np.stack([tokenize(t, self.vocab, max_tokens) for t in meta["instructions"]])
        self.tokens = torch.as_tensor(toks)[data.get("instruction_id")]
        self.chunk = data.get("chunk").float()
        self.dt = data.get("dt").float().reshape(n, 1)
        self.is_init = data.get("is_init").reshape(n, 1)
        ep = data.get("episode").numpy()
        self.starts = torch.as_tensor(np.flatnonzero(np.r_[True, ep[1:] != ep[:-1]]))
        self.lengths = torch.as_tensor(np.diff(np.r_[self.starts.numpy(), n]))
        self.n_episodes = len(self.starts)

    def images_at(self, idx: torch.Tensor) -> list[torch.Tensor]:
        return [img[idx].permute(0, 3, 1, 2).float() / 255.0 for img in self.images]


def resolve_device(name: str = "auto") -> torch.device:
    """``auto`` (CUDA when available, else CPU), ``cpu``, ``cuda`` or ``cuda:N``."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cpu":
        return torch.device("cpu")
    if name == "cuda" or (name.startswith("cuda:") and name[5:].isdigit()):
        if not torch.cuda.is_available():
            raise ValueError(f"device {name!r} requested, but this torch ({torch.__version__}) sees no CUDA device; "
                             "use --device cpu or auto")
        if name != "cuda" and int(name[5:]) >= torch.cuda.device_count():
            raise ValueError(f"device {name!r} requested, but only {torch.cuda.device_count()} CUDA device(s) exist")
        return torch.device(name)
    raise ValueError(f"unknown device {name!r}; expected auto, cpu, cuda or cuda:N")


def env_policy_defaults(env_id: str, action_dim: int) -> dict[str, Any]:
    """Policy settings a task implies: its action size, and relative chunks only where
    actions are absolute joint targets (the task's ``action_kind``)."""
    kind = task_spec(env_id).action_kind
    return {"action_dim": int(action_dim), "relative_actions": kind == "joint_position"}


def _normalise(policy: MemoryPolicy, demos: Demos) -> None:
    policy.obs_mean.copy_(demos.obs.mean(0))
    policy.obs_std.copy_(demos.obs.std(0).clamp(min=1e-3))
    flat = (demos.chunk - policy.action_reference(demos.obs)).reshape(-1, demos.chunk.shape[-1])
    policy.act_mean.copy_(flat.mean(0))
    policy.act_std.copy_(flat.std(0).clamp(min=1e-3))


class EATBSampler:
    """The B active episodes of EATB: pointers and detached hidden states."""

    def __init__(self, demos: Demos, b: int, k: int, d_h: int, gen: torch.Generator) -> None:
        self.demos, self.b, self.k, self.gen = demos, b, k, gen
        self.ep = torch.randint(demos.n_episodes, (b,), generator=gen)
        self.ptr = torch.zeros(b, dtype=torch.long)
        self.h = torch.zeros(b, d_h)

    def batch(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Row indices (B, K) and validity mask (B, K)."""
        offs = self.ptr[:, None] + torch.arange(self.k)[None]
        valid = offs < self.demos.lengths[self.ep][:, None]
        idx = self.demos.starts[self.ep][:, None] + offs
        idx = torch.where(valid, idx, self.demos.starts[self.ep][:, None])
        return idx, valid

    def advance(self, h_final: torch.Tensor) -> None:
        self.h = h_final.detach()
        self.ptr += self.k
        done = self.ptr >= self.demos.lengths[self.ep]
        if done.any():
            self.ep[done] = torch.randint(self.demos.n_episodes, (int(done.sum()),), generator=self.gen)
            self.ptr[done] = 0
            self.h[done] = 0.0


def _unroll(policy: MemoryPolicy, demos: Demos, idx: torch.Tensor, valid: torch.Tensor,
            h0: torch.Tensor, shift: int = 0,
            gen: torch.Generator | None = None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Encode dataset rows idx (B, T) on the policy's device and run the memory over them
    (``MemoryPolicy.unroll``); returns x (B, T, Dx), h per step (B, T, Dh), final h.
    Camera images are randomly shifted by up to ``shift`` pixels (``augment.random_shift``,
    offsets drawn on ``gen``)."""
    dev = policy.obs_mean.device
    b, t = idx.shape
    flat = idx.reshape(-1)
    imgs = None
    if demos.images:
        imgs = [img.to(dev) for img in demos.images_at(flat)]
        if shift and gen is not None:
            imgs = [random_shift(img, shift, gen) for img in imgs]
    x = policy.encode(demos.obs[flat].to(dev), demos.tokens[flat].to(dev), imgs).view(b, t, -1)
    hs, h = policy.unroll(x, h0.to(dev), demos.dt[idx].to(dev), demos.is_init[idx].to(dev), valid.to(dev))
    return x, hs, h


def train(dataset: str | Path, agent: str, out: str | Path, cfg: TrainConfig = TrainConfig(),
          policy_overrides: dict[str, Any] | None = None,
          on_log: Callable[[dict[str, Any]], None] | None = None, device: str = "auto",
          replace: bool = False) -> Path:
    """Train ``agent`` on a dataset folder on ``device`` (see ``resolve_device``); write the
    checkpoint (CPU tensors) to ``out``; return its path. ``out`` must be new or (with
    ``replace``) a checkpoint (``claim_checkpoint``), checked before training starts."""
    claim_checkpoint(out, replace)
    dev = resolve_device(device)
    demos = Demos(dataset, (policy_overrides or {}).get("max_tokens", config_for(agent).max_tokens))
    pcfg: PolicyConfig = config_for(agent, **{**env_policy_defaults(demos.meta["env_id"], demos.chunk.shape[-1]),
                                             **(policy_overrides or {})})
    shift = cfg.image_shift if demos.camera_keys else 0
    if demos.chunk.shape[1:] != (pcfg.horizon, pcfg.action_dim):
        raise ValueError(f"dataset chunks have shape {tuple(demos.chunk.shape[1:])}, the policy expects "
                         f"(H, Da) = ({pcfg.horizon}, {pcfg.action_dim})")
    gen = torch.Generator().manual_seed(cfg.seed)
    torch.manual_seed(cfg.seed)  # parameter init (module constructors draw from the global generator)
    policy = MemoryPolicy(pcfg, demos.obs.shape[1], len(demos.vocab), len(demos.camera_keys))
    _normalise(policy, demos)
    policy.to(dev)
    opt = torch.optim.AdamW(policy.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    sched = torch.optim.lr_scheduler.LambdaLR(
        opt, lambda s: 0.1 + 0.9 * 0.5 * (1 + np.cos(np.pi * min(s, cfg.steps) / cfg.steps)))
    sampler = EATBSampler(demos, cfg.batch_episodes, cfg.unroll, pcfg.d_h, gen)
    mean_len = float(demos.lengths.float().mean())
    full_b = max(1, int(round(cfg.batch_episodes * cfg.unroll / mean_len)))
    log: list[dict[str, Any]] = []
    t0, running, seen = time.perf_counter(), [], 0
    for step in range(1, cfg.steps + 1):
        if cfg.mode == "eatb":
            idx, valid = sampler.batch()
            x, hs, h_final = _unroll(policy, demos, idx, valid, sampler.h, shift, gen)
        elif cfg.mode == "shuffled":
            idx = torch.randint(demos.obs.shape[0], (cfg.batch_episodes * cfg.unroll, 1), generator=gen)
            valid = torch.ones_like(idx, dtype=torch.bool)
            x, hs, h_final = _unroll(policy, demos, idx, valid, torch.zeros(idx.shape[0], pcfg.d_h), shift, gen)
        else:
            eps = torch.randint(demos.n_episodes, (full_b,), generator=gen)
            t = int(demos.lengths[eps].max())
            offs = torch.arange(t)[None]
            valid = offs < demos.lengths[eps][:, None]
            idx = torch.where(valid, demos.starts[eps][:, None] + offs, demos.starts[eps][:, None])
            x, hs, h_final = _unroll(policy, demos, idx, valid, torch.zeros(full_b, pcfg.d_h), shift, gen)
        flat = idx.reshape(-1)
        loss = policy.flow_loss(x.reshape(flat.shape[0], -1), hs.reshape(flat.shape[0], -1), demos.chunk[flat].to(dev),
                                gen, weight=valid.reshape(-1).float().to(dev),
                                ref=policy.action_reference(demos.obs[flat]).to(dev))
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(policy.parameters(), cfg.grad_clip)
        opt.step()
        sched.step()
        if cfg.mode == "eatb":
            sampler.advance(h_final.cpu())
        running.append(loss.item())
        seen += int(valid.sum())
        if step % cfg.log_every == 0 or step == cfg.steps:
            entry = {"step": step, "loss": float(np.mean(running)), "seconds": round(time.perf_counter() - t0, 1),
                     "chunks_per_s": round(seen / max(time.perf_counter() - t0, 1e-9), 1)}
            running = []
            log.append(entry)
            if on_log is not None:
                on_log(entry)
    policy_config, train_config = pcfg.to_dict(), asdict(cfg)
    if not demos.camera_keys:  # fields that only camera tracks use stay out of state configs (and hashes)
        policy_config.pop("image_encoder")
        train_config.pop("image_shift")
    return save_checkpoint(out, {
        "agent": agent, "policy_config": policy_config, "env_id": demos.meta["env_id"],
        "track": demos.meta["track"], "state_keys": demos.state_keys, "camera_keys": demos.camera_keys,
        "obs_dim": int(demos.obs.shape[1]), "vocab": demos.vocab,
        "state_dict": {k: v.cpu() for k, v in policy.state_dict().items()}, "device": str(dev),
        "dataset_sha256": demos.meta["sha256"], "train_config": train_config, "log": log})
