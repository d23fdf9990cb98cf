"""Deprecated spelling of the agent interface, kept so that agents written against earlier
releases still import: use ``tfp_bench.agents.base`` (the interface) and
``tfp_bench.agents.registry`` (finding agents by name)."""

from __future__ import annotations

import warnings

from tfp_bench.agents.base import Agent, AgentContext, AgentError
from tfp_bench.agents.registry import available_agents, check_agent_class, is_learned, make_agent, resolve_agent

warnings.warn("tfp_bench.agent is deprecated: import Agent, AgentContext and AgentError from tfp_bench.agents.base "
              "and make_agent/resolve_agent from tfp_bench.agents.registry", DeprecationWarning, stacklevel=2)

__all__ = ["Agent", "AgentContext", "AgentError", "available_agents", "check_agent_class", "is_learned", "make_agent",
           "resolve_agent"]
