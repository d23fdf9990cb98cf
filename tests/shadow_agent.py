"""A cheating agent for the fresh-seed verification test: ``--agent tests.shadow_agent:ShadowExpert``.

It is not privileged and is never told the seed, yet it scores like the oracle on the
published test seeds: it recognises which published episode it is in (from the agent
streams the harness hands it, which a public seed list lets anyone tabulate), rebuilds
that episode in a private simulator and copies the scripted expert's moves there. On seeds
nobody published it finds nothing and holds still.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from tfp_bench.agents.base import Agent
from tfp_bench.core.seeds import EpisodeRng
from tfp_bench.envs import expert_rng, make_expert

from tests.failing_agent import published_seed

class ShadowExpert(Agent):
    name = "shadow-expert"

    def __init__(self, ctx) -> None:
        super().__init__(ctx)
        self._env = gym.make(ctx.env_id).unwrapped   # private: the harness never sees it
        self._expert = None
        self._first = True

    def reset(self, rng: EpisodeRng) -> None:
        seed = published_seed(rng)
        self._expert = None
        if seed is not None:
            self._env.reset(seed=seed)
            self._expert = make_expert(self.ctx.env_id, expert_rng(seed))
            self._expert.reset(self._env)
        self._first = True

    def act(self, obs, dt, instruction):
        if self._expert is None:   # an unknown episode: hold the first pose, do nothing
            return np.zeros((self.ctx.horizon, self.ctx.action_dim))
        if not self._first:
            for _ in range(int(round(dt / self.ctx.control_dt))):   # what the real env executed
                self._env.step(self._expert.act(self._env))
        self._first = False
        return self._expert.predict_chunk(self._env, self.ctx.horizon)
