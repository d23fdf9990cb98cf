"""The agent interface every policy implements (how agents are found by name is in
``tfp_bench.agents.registry``).

An agent is driven once per query by the executor's loop::

    agent = make_agent("oracle", AgentContext(env_id=..., obs_mode=..., ...))
    agent.bind_env(env)            # privileged agents only (the scripted oracle)
    agent.reset(rng)               # at each episode start (after env.reset)
    chunk = agent.act(obs, dt, instruction)   # (H, Da) float
    agent.memory_state()           # (d_h,) belief for analysis, or None
    agent.introspection()          # gates etc. of the last act, with --record-memory

``rng`` is the episode's :class:`~tfp_bench.core.seeds.EpisodeRng`: generators of the
episode's agent streams, never the episode seed (so an agent cannot rebuild the episode in
a private simulator; verification re-runs entries on unpublished seeds to catch one that
recognises published episodes). ``dt`` is the seconds elapsed since the previous query (``H * control_dt`` at the first,
see ``tfp_bench.harness.executor``). Agents written outside this repository plug in through a
Python entry point in the group ``tfp_bench.agents`` (``name = "pkg.module:Class"``) or
directly as ``--agent pkg.module:Class``; the class is called with an ``AgentContext``.
A memory module from another package (entry-point group ``tfp_bench.memories``, or its
``pkg.module:Class`` given as ``--memory``) makes a learned agent of the shared policy.
The interface is per episode (batch 1), so that evaluation workers stay independent and
resumable; the harness wraps an agent as a TensorDict module (``harness.AgentPolicy``).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tfp_bench.core.seeds import EpisodeRng


@dataclass(frozen=True)
class AgentContext:
    """What an agent is told when it is built.

    Attributes:
        env_id: the task id (e.g. ``TFP/ObjectSwap-v0``).
        obs_mode: the track (``state``, ``rgb``, ``state+rgb``).
        horizon: H, rows of each chunk.
        action_low, action_high: per-step action bounds (Da,).
        control_dt: seconds per control step.
        options: agent-specific settings (e.g. a checkpoint path).
    """

    env_id: str
    obs_mode: str
    horizon: int
    action_low: tuple[float, ...]
    action_high: tuple[float, ...]
    control_dt: float
    options: Mapping[str, Any] = field(default_factory=dict)

    @property
    def action_dim(self) -> int:
        return len(self.action_low)


class Agent(ABC):
    """Base class of agents (see the module doc for the call order)."""

    #: name recorded in results files
    name: str = "agent"
    #: privileged agents get ``bind_env`` with the simulator (never allowed on leaderboards
    #: as a policy; the oracle is the scripted-expert reference)
    privileged: bool = False
    #: whether the agent loads weights from ``ctx.options["checkpoint"]`` (the CLI refuses
    #: ``--checkpoint`` for one that does not, instead of ignoring it)
    uses_checkpoint: bool = False

    def __init__(self, ctx: AgentContext) -> None:
        self.ctx = ctx

    def bind_env(self, env) -> None:
        """Called once with the raw env for privileged agents; ignored otherwise."""

    @abstractmethod
    def reset(self, rng: EpisodeRng) -> None:
        """Start a new episode: clear memory, and draw any sampling from ``rng``
        (``rng.generator()``, or ``rng.seed32()`` to seed another library's generator)."""

    @abstractmethod
    def act(self, obs: Mapping[str, Any], dt: float, instruction: str) -> np.ndarray:
        """A chunk (H, Da) for the current observation and elapsed interval ``dt`` (s)."""

    def memory_state(self) -> np.ndarray | None:
        """The current belief (d_h,), or None for memoryless agents."""
        return None

    def introspection(self) -> dict[str, np.ndarray]:
        """What the last ``act`` did inside the agent, for ``--record-memory``: 1-D float
        arrays by name ({} when there is nothing to show). The learned agents give
        ``x`` (Dx,) the encoded observation, ``state`` the flattened state input, and
        their memory's gates ``tau``, ``k`` (retention) and ``g = 1 - k`` (write gain),
        each (d_h,), where the memory has them (``agents/memory.py``). Called only when
        :attr:`record_introspection` is True, which the harness sets before the episode."""
        return {}

    #: set by the harness when the run records memory; an agent may skip the work otherwise
    record_introspection: bool = False

    def config(self) -> dict[str, Any]:
        """Settings that define the agent, recorded (and hashed) in results."""
        return {}

    def checkpoint_path(self) -> str | None:
        """Path of the weights used, hashed into results; None for scripted agents."""
        return None

    def weights_sha256(self) -> str | None:
        """sha256 of the weights alone (``checkpoint.weights_sha256``), recorded in results
        beside the checkpoint file's: a retraining that gives the same weights in a file
        that differs (its training log holds timings) is recognised by it. None where the
        agent has no tfp-bench checkpoint."""
        return None


class AgentError(ValueError):
    """An agent returned something the executor cannot run."""
