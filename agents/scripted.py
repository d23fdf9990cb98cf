"""Reference agents with no learning: the scripted-expert oracle and a seeded random agent."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from tfp_bench.agents.base import Agent, AgentContext
from tfp_bench.core.seeds import EXPERT_STREAM, RANDOM_AGENT_STREAM, EpisodeRng
from tfp_bench.envs import make_expert


class OracleAgent(Agent):
    """The task's scripted expert (privileged simulator state) as an agent, so that it
    runs through the same executor as every policy. It reads how many actions of its last
    chunk were executed from ``dt`` and drops exactly those."""

    name = "oracle"
    privileged = True

    def __init__(self, ctx: AgentContext) -> None:
        super().__init__(ctx)
        self._env = None
        self._expert = None
        self._first = True

    def bind_env(self, env) -> None:
        self._env = env.unwrapped

    def reset(self, rng: EpisodeRng) -> None:
        if self._env is None:
            raise RuntimeError("OracleAgent needs bind_env(env) before reset (it is privileged)")
        # the expert's stream, which the harness gives privileged agents only
        self._expert = make_expert(self.ctx.env_id, rng.generator(EXPERT_STREAM))
        self._expert.reset(self._env)
        self._first = True

    def act(self, obs: Mapping[str, Any], dt: float, instruction: str) -> np.ndarray:
        if not self._first:
            for _ in range(int(round(dt / self.ctx.control_dt))):
                self._expert.act(self._env)
        self._first = False
        return self._expert.predict_chunk(self._env, self.ctx.horizon)


class RandomAgent(Agent):
    """Chunks of actions drawn uniformly from the action bounds, seeded per episode."""

    name = "random"

    def __init__(self, ctx: AgentContext) -> None:
        super().__init__(ctx)
        self._rng = np.random.default_rng(0)

    def reset(self, rng: EpisodeRng) -> None:
        self._rng = rng.generator(RANDOM_AGENT_STREAM)

    def act(self, obs: Mapping[str, Any], dt: float, instruction: str) -> np.ndarray:
        low, high = np.asarray(self.ctx.action_low), np.asarray(self.ctx.action_high)
        return self._rng.uniform(low, high, size=(self.ctx.horizon, len(low)))
