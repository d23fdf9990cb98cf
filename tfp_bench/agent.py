"""The agent interface every policy implements, and how agents are found by name.

An agent is driven once per query by the executor's loop::

    agent = make_agent("oracle", AgentContext(env_id=..., obs_mode=..., ...))
    agent.bind_env(env)            # privileged agents only (the scripted oracle)
    agent.reset(seed)              # at each episode start (after env.reset)
    chunk = agent.act(obs, dt, instruction)   # (H, Da) float
    agent.memory_state()           # (d_h,) belief for analysis, or None
    agent.introspection()          # gates etc. of the last act, with --record-memory

``dt`` is the seconds elapsed since the previous query (``H * control_dt`` at the first,
see ``tfp_bench.executor``). Agents written outside this repository plug in through a
Python entry point in the group ``tfp_bench.agents`` (``name = "pkg.module:Class"``) or
directly as ``--agent pkg.module:Class``; the class is called with an ``AgentContext``.
A memory module from another package (entry-point group ``tfp_bench.memories``, or its
``pkg.module:Class`` given as ``--memory``) makes a learned agent of the shared policy.
The interface is per episode (batch 1), so that evaluation workers stay independent and
resumable; the harness wraps an agent as a TensorDict module (``harness.AgentPolicy``).
"""

from __future__ import annotations

import importlib
import importlib.metadata as md
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

ENTRY_POINT_GROUP = "tfp_bench.agents"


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
    def reset(self, seed: int) -> None:
        """Start a new episode (clear memory; seed any sampling from ``seed``)."""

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


# ------------------------------------------------------------------ registry
#: the scripted reference agents and the policy-server client; the learned ones are one per row of
#: ``tfp_bench.agents.memory.MEMORIES`` (``learned_agent_names``)
SCRIPTED_AGENTS: dict[str, str] = {
    "oracle": "tfp_bench.agents.scripted:OracleAgent",
    "random": "tfp_bench.agents.scripted:RandomAgent",
    "intercept-ref": "tfp_bench.agents.intercept:InterceptReference",
    "intercept-ref-nodt": "tfp_bench.agents.intercept:InterceptReferenceNoDt",
    "intercept-memoryless": "tfp_bench.agents.intercept:InterceptMemoryless",
    # not scripted: the client of a policy server (``tfp-bench serve``), with option remote = ws://host:port
    "remote": "tfp_bench.agents.remote:RemoteAgent",
}
LEARNED_AGENT = "tfp_bench.agents.learned:LearnedAgent"


def learned_agent_names() -> tuple[str, ...]:
    """The learned agents by name: one per memory of ``MEMORIES``, then one per memory of
    another package's entry point (group ``tfp_bench.memories``; imports torch)."""
    from tfp_bench.agents.memory import memory_names

    return memory_names()


def is_learned(name: str) -> bool:
    """Whether ``name`` is a learned agent: a memory's name, or a ``package.module:Class``
    target naming a memory (then the shared policy is trained with that memory)."""
    if name in learned_agent_names():
        return True
    if ":" not in name:
        return False
    from tfp_bench.agents.memory import is_memory_target

    try:
        return is_memory_target(_load(name))
    except ValueError:
        return False


def available_agents() -> dict[str, str]:
    """Agent name -> what builds it (``module:Class``) for built-ins and installed entry points."""
    out = dict(SCRIPTED_AGENTS)
    out.update({name: f"{LEARNED_AGENT} (memory {name!r})" for name in learned_agent_names()})
    for ep in md.entry_points(group=ENTRY_POINT_GROUP):
        out.setdefault(ep.name, ep.value)
    return out


def load_target(target: str, what: str = "agent") -> Any:
    """What a ``package.module:Attr`` target names (``what``: the word its errors use);
    ValueError when it cannot be imported or found."""
    module, _, attr = target.partition(":")
    if not module or not attr:
        raise ValueError(f"{what} target must look like 'package.module:Class', got {target!r}")
    try:
        obj = importlib.import_module(module)
    except ImportError as exc:
        raise ValueError(f"cannot import {what} module {module!r} (from {target!r}): {exc}") from exc
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise ValueError(f"module {module!r} has no attribute {attr!r} (from {target!r})")
        obj = getattr(obj, part)
    return obj


def _load(target: str) -> Callable[[AgentContext], Agent]:
    return load_target(target, "agent")


def resolve_agent(name: str) -> Callable[[AgentContext], Agent]:
    """The agent class for a registered name or a ``module:Class`` target (an Agent class,
    or a memory class, which makes the learned agent of that memory)."""
    if is_learned(name):
        from tfp_bench.agents.learned import learned_agent_class

        return learned_agent_class(name)
    agents = available_agents()
    if name in agents:
        return _load(agents[name])
    if ":" in name:
        return _load(name)
    raise ValueError(f"unknown agent {name!r}; valid agents: {', '.join(sorted(agents))} "
                     f"(or 'package.module:Class')")


def make_agent(name: str, ctx: AgentContext) -> Agent:
    """Build an agent by name or ``module:Class``."""
    cls = check_agent_class(name, resolve_agent(name))
    agent = cls(ctx)
    if not isinstance(agent, Agent):
        raise ValueError(f"{name!r} built a {type(agent).__name__}, which is not a tfp_bench.agent.Agent")
    return agent


def check_agent_class(name: str, cls: Any) -> type[Agent]:
    """``cls`` if it is an :class:`Agent` subclass, else ValueError (checked before anything
    is constructed, so a wrong ``--agent`` runs none of its code)."""
    if not (isinstance(cls, type) and issubclass(cls, Agent)):
        what = cls.__name__ if isinstance(cls, type) else type(cls).__name__
        raise ValueError(f"{name!r} names {what}, which is not a subclass of tfp_bench.agent.Agent "
                         "(see CONTRIBUTING.md, Writing and submitting an agent)")
    return cls
