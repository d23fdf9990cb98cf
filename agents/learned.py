"""The learned memory agents as :class:`tfp_bench.agents.base.Agent` s, loaded from a checkpoint:
one agent per memory (``memory.memory_spec``; ``learned_agent_class``)."""

from __future__ import annotations

from collections.abc import Mapping
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import torch

from tfp_bench.agents.base import Agent, AgentContext
from tfp_bench.agents.checkpoint import DEFAULT_DIR, find_checkpoint, load_checkpoint, recipe, weights_sha256
from tfp_bench.core.budgets import DEFAULT_BUDGET
from tfp_bench.core.seeds import SAMPLE_STREAM, EpisodeRng

from .features import flatten_state, tokenize
from .memory import memory_spec
from .model import MemoryPolicy


class LearnedAgent(Agent):
    """A trained MemoryPolicy: per query, encode -> memory step with the measured dt ->
    sample a chunk (``euler_steps`` Euler steps) with a generator seeded by the episode seed.

    ``ctx.options``: ``checkpoint`` names the weights; without it they are looked up with
    ``checkpoint.find_checkpoint`` from ``budget`` (default ``standard``, the commands' default), ``train_seed``
    (default 0) and ``checkpoint_dir`` (default ``checkpoints``). ``noise_scale`` scales the initial flow noise
    (default 1: sample the learned chunk distribution; 0: integrate from the noise's mean, one central chunk); a
    value other than 1 is part of the agent's config (and so of its results' config hash).
    """

    memory_kind = "tfp"
    uses_checkpoint = True

    def __init__(self, ctx: AgentContext) -> None:
        super().__init__(ctx)
        self.name = self.memory_kind
        given = ctx.options.get("checkpoint")
        budget = str(ctx.options.get("budget") or DEFAULT_BUDGET)
        seed = int(ctx.options.get("train_seed", 0))
        root = Path(ctx.options.get("checkpoint_dir") or DEFAULT_DIR)
        path = given or find_checkpoint(self.name, ctx.env_id, ctx.obs_mode, budget, seed, root)
        if not given and not path.exists():
            raise ValueError(f"no checkpoint for agent {self.name!r} on {ctx.env_id} ({ctx.obs_mode} track, budget "
                             f"{budget!r}) at {path}; train one with `tfp-bench train --agent {self.name} "
                             f"--env {ctx.env_id} --budget {budget}`")
        self._path = str(path)
        self.ck = load_checkpoint(path, agent=self.name, env_id=ctx.env_id, track=ctx.obs_mode)
        self.policy = MemoryPolicy.from_checkpoint(self.ck)
        if self.policy.cfg.horizon != ctx.horizon:
            raise ValueError(f"checkpoint {path} predicts chunks of H={self.policy.cfg.horizon}, "
                             f"the executor runs H={ctx.horizon}")
        noise = ctx.options.get("noise_scale", 1.0)
        if isinstance(noise, bool) or not isinstance(noise, (int, float)) or not 0.0 <= float(noise) < float("inf"):
            raise ValueError(f"option noise_scale must be a finite number >= 0, got {noise!r}")
        self.noise_scale = float(noise)
        self._tokens: dict[str, torch.Tensor] = {}
        self.h = self.policy.initial_state(1)
        self._first = True
        self._gen = torch.Generator()
        self._introspection: dict[str, np.ndarray] = {}

    def reset(self, rng: EpisodeRng) -> None:
        self.h = self.policy.initial_state(1)
        self._first = True
        self._gen = torch.Generator().manual_seed(rng.seed32(SAMPLE_STREAM))

    @torch.no_grad()
    def act(self, obs: Mapping[str, Any], dt: float, instruction: str) -> np.ndarray:
        if instruction not in self._tokens:
            self._tokens[instruction] = torch.as_tensor(
                tokenize(instruction, self.ck["vocab"], self.policy.cfg.max_tokens))[None]
        state = torch.as_tensor(flatten_state(obs, self.ck["state_keys"]))[None]
        images = [torch.as_tensor(np.asarray(obs[k])).permute(2, 0, 1)[None].float() / 255.0
                  for k in self.ck["camera_keys"]] or None
        x = self.policy.encode(state, self._tokens[instruction], images)
        is_init = torch.tensor([[self._first]])
        dt_t = torch.tensor([[float(dt)]])
        if self.record_introspection:
            gates = self.policy.memory_gates(x, self.h, dt_t, is_init)
            self._introspection = {"x": x[0].numpy().copy(), "state": state[0].numpy().copy(),
                                   **{k: v[0].numpy().copy() for k, v in gates.items()}}
        self.h = self.policy.step_memory(x, self.h, dt_t, is_init)
        self._first = False
        return self.policy.sample(x, self.h, self._gen, ref=self.policy.action_reference(state),
                                  noise_scale=self.noise_scale)[0].numpy()

    def memory_state(self) -> np.ndarray | None:
        return self.h[0].numpy().copy() if self.h.shape[1] else None

    def introspection(self) -> dict[str, np.ndarray]:
        return dict(self._introspection)

    def config(self) -> dict[str, Any]:
        out = recipe(self.ck)
        if self.noise_scale != 1.0:  # the default stays out, so earlier results keep their hashes
            out["noise_scale"] = self.noise_scale
        return out

    def checkpoint_path(self) -> str | None:
        return self._path

    def weights_sha256(self) -> str | None:
        return str(self.ck.get("weights_sha256") or weights_sha256(self.ck["state_dict"]))


@cache
def learned_agent_class(memory: str) -> type[LearnedAgent]:
    """The agent class of a memory (``memory.memory_spec``: built-in, plugin or
    ``package.module:Class``), one class per memory, made once."""
    try:
        spec = memory_spec(memory)
    except ValueError as exc:
        raise ValueError(f"unknown learned agent {memory!r}: {exc}") from exc
    name = "".join(ch for ch in memory.replace("-", " ").replace(".", " ").replace(":", " ").title() if ch.isalnum())
    return type(name + "Agent", (LearnedAgent,), {"memory_kind": memory, "__module__": __name__,
                                                  "__doc__": f"The {memory!r} memory agent: {spec.summary}."})
