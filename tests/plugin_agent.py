"""An agent defined outside the package, loaded by ``module:Class`` in the tests."""

from __future__ import annotations

import numpy as np

from tfp_bench.agents.base import Agent


class HoldHomeAgent(Agent):
    """Always commands the home pose with the gripper open."""

    name = "hold-home"

    def reset(self, rng) -> None:
        self.queries = 0

    def act(self, obs, dt, instruction):
        from tfp_bench.envs.a1.scene import HOME_QPOS

        self.queries += 1
        return np.tile(np.concatenate([HOME_QPOS, [0.0]]), (self.ctx.horizon, 1))


class NaNAgent(HoldHomeAgent):
    name = "nan-agent"

    def act(self, obs, dt, instruction):
        out = super().act(obs, dt, instruction)
        out[2, 1] = np.nan
        return out


class NotAnAgent:
    def __init__(self, ctx):
        pass


class SideEffectAgent:
    """Not an Agent, and constructing it leaves a mark: the CLI must refuse it unbuilt."""

    def __init__(self, ctx):
        import os
        from pathlib import Path

        Path(os.environ["TFP_TEST_MARKER"]).touch()
