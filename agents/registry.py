"""How agents are found by name: the built-in scripted agents, one learned agent per memory
of ``MEMORIES``, installed entry points (group ``tfp_bench.agents``) and
``package.module:Class`` targets."""

from __future__ import annotations

import importlib.metadata as md
import inspect
from collections.abc import Callable
from typing import Any

from tfp_bench.core.targets import load_target

from .base import Agent, AgentContext
from .learned import learned_agent_class
from .memory import is_memory_target, memory_names

ENTRY_POINT_GROUP = "tfp_bench.agents"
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
    another package's entry point (group ``tfp_bench.memories``)."""
    return memory_names()


def is_learned(name: str) -> bool:
    """Whether ``name`` is a learned agent: a memory's name, or a ``package.module:Class``
    target naming a memory (then the shared policy is trained with that memory)."""
    if name in learned_agent_names():
        return True
    if ":" not in name:
        return False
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


def names_outside_code(name: str) -> bool:
    """Whether an agent (or memory) name imports code from outside this package and its
    installed plug-ins: a ``package.module:Class`` target that is not tfp-bench's own (a
    file's or a spec's name is only imported with an explicit opt-in, e.g. ``--trust-code``)."""
    name = str(name)
    return ":" in name and not name.startswith("tfp_bench.") and name not in available_agents()


def _load(target: str) -> Callable[[AgentContext], Agent]:
    return load_target(target, "agent")


def resolve_agent(name: str) -> Callable[[AgentContext], Agent]:
    """The agent class for a registered name or a ``module:Class`` target (an Agent class,
    or a memory class, which makes the learned agent of that memory)."""
    if is_learned(name):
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
        raise ValueError(f"{name!r} built a {type(agent).__name__}, which is not a tfp_bench.agents.base.Agent")
    return agent


def check_agent_class(name: str, cls: Any) -> type[Agent]:
    """``cls`` if it is an :class:`Agent` subclass, else ValueError (checked before anything
    is constructed, so a wrong ``--agent`` runs none of its code)."""
    if not (isinstance(cls, type) and issubclass(cls, Agent)):
        what = cls.__name__ if isinstance(cls, type) else type(cls).__name__
        raise ValueError(f"{name!r} names {what}, which is not a subclass of tfp_bench.agents.base.Agent "
                         "(see CONTRIBUTING.md, Writing and submitting an agent)")
    if inspect.isabstract(cls):
        missing = ", ".join(sorted(getattr(cls, "__abstractmethods__", ())))
        raise ValueError(f"{name!r} names {cls.__name__}, an abstract class: it does not implement {missing} "
                         "(name a concrete Agent subclass)")
    return cls
