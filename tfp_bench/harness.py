"""The TorchRL side of evaluation: a task wrapped as a TorchRL env whose every step is one
policy query through the shared executor, an agent wrapped as a TensorDict module, and
one episode run as a TorchRL rollout.

Keys of an episode TensorDict (batch [T], T = queries): the observation keys of the
track, ``dt`` (1,), ``is_init`` (1,), ``action`` (H, Da) the full chunk the agent
returned, ``memory`` (d_h,) when the agent exposes one, privileged ``stage``/``success``
at the query, and under ``next``: ``executed``, ``planned``, ``reward``, ``done`` etc.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.data import Composite, Unbounded
from torchrl.envs import GymWrapper, InitTracker, TransformedEnv
from torchrl.envs.libs.gym import default_info_dict_reader

import tfp_bench  # noqa: F401  (registers the envs)
from tfp_bench.agent import Agent, AgentContext, AgentError, make_agent
from tfp_bench.envs import check_obs_mode, track_env_kwargs
from tfp_bench.executor import ChunkExecutor, ExecutorConfig, check_chunk, schedule_stats
from tfp_bench.memory_trace import INTROSPECT_KEY, trace_of

INFO_SPEC = Composite(
    executed=Unbounded(shape=(), dtype=torch.int64),
    planned=Unbounded(shape=(), dtype=torch.int64),
    success=Unbounded(shape=(), dtype=torch.bool),
    stage=Unbounded(shape=(), dtype=torch.int64),
)


def make_env(env_id: str, obs_mode: str, executor: ExecutorConfig,
             perturbation: str | None = None, render: bool = False) -> tuple[TransformedEnv, ChunkExecutor]:
    """The TorchRL env (one step = one query) and the executor wrapper inside it;
    ``perturbation`` (``"dim:level"``) is passed to the env; ``render`` makes it with
    ``render_mode="rgb_array"`` (for videos)."""
    check_obs_mode(env_id, obs_mode)  # an unknown env id fails here too, listing the valid ones
    kwargs = track_env_kwargs(env_id, obs_mode)
    if perturbation is not None:
        kwargs["perturbation"] = perturbation
    if render:
        kwargs["render_mode"] = "rgb_array"
    chunked = ChunkExecutor(gym.make(env_id, obs_mode=obs_mode, **kwargs), executor)
    base = GymWrapper(chunked)
    base.set_info_dict_reader(default_info_dict_reader(list(INFO_SPEC.keys()), spec=INFO_SPEC))
    return TransformedEnv(base, InitTracker()), chunked


def agent_context(env_id: str, obs_mode: str, chunked: ChunkExecutor, options: dict[str, Any] | None = None) -> AgentContext:
    inner = chunked.env.action_space
    return AgentContext(env_id=env_id, obs_mode=obs_mode, horizon=chunked.config.horizon,
                        action_low=tuple(float(v) for v in inner.low),
                        action_high=tuple(float(v) for v in inner.high),
                        control_dt=chunked.control_dt, options=dict(options or {}))


class AgentPolicy(TensorDictModuleBase):
    """An :class:`~tfp_bench.agent.Agent` as a TensorDict module (batch size 1).

    Reads the track's observation keys, ``dt`` and ``is_init``; on ``is_init`` it resets
    the agent with the episode seed (``self.seed``, set by the harness) so recurrent state
    is carried within an episode and cleared at its start; writes ``action`` (H, Da),
    ``memory`` when the agent has one and, when the agent records introspection, its
    ``Agent.introspection()`` under ``introspect``.
    """

    def __init__(self, agent: Agent, obs_keys: list[str], horizon: int, action_dim: int) -> None:
        super().__init__()
        self.agent = agent
        self.obs_keys = obs_keys
        self.in_keys = [*obs_keys, "dt", "is_init"]
        self.out_keys = ["action", "memory"]
        self.horizon, self.action_dim = horizon, action_dim
        self.seed = 0

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        if bool(td.get("is_init").item()):
            self.agent.reset(self.seed)
        obs = {k: td.get(k).numpy() for k in self.obs_keys if k != "instruction"}
        instruction = td.get("instruction")
        instruction = instruction if isinstance(instruction, str) else str(getattr(instruction, "data", instruction))
        obs["instruction"] = instruction
        dt = float(td.get("dt").item())
        chunk = check_chunk(self.agent.act(obs, dt, instruction), self.horizon, self.action_dim,
                            source=f"the chunk returned by agent {self.agent.name!r}", error=AgentError)
        td.set("action", torch.as_tensor(chunk, dtype=torch.float32))
        mem = self.agent.memory_state()
        if mem is not None:
            td.set("memory", torch.as_tensor(np.asarray(mem), dtype=torch.float32))
        if self.agent.record_introspection:
            for key, value in self.agent.introspection().items():
                td.set((INTROSPECT_KEY, key), torch.as_tensor(np.asarray(value), dtype=torch.float32))
        return td


@dataclass
class Session:
    """An env, its executor and an agent bound together, reused across episodes."""

    env: TransformedEnv
    chunked: ChunkExecutor
    agent: Agent
    policy: AgentPolicy
    env_id: str
    obs_mode: str

    @classmethod
    def build(cls, env_id: str, obs_mode: str, agent_name: str, executor: ExecutorConfig,
              agent_options: dict[str, Any] | None = None, perturbation: str | None = None,
              record_memory: bool = False, render: bool = False) -> Session:
        """``record_memory``: the agent records its introspection at every query
        (:meth:`trace` then builds the episode's memory trace); ``render``: the env can
        render frames for videos (``ChunkExecutor.film``)."""
        env, chunked = make_env(env_id, obs_mode, executor, perturbation, render)
        agent = make_agent(agent_name, agent_context(env_id, obs_mode, chunked, agent_options))
        if agent.privileged:
            agent.bind_env(chunked)
        agent.record_introspection = bool(record_memory)
        obs_keys = [k for k in chunked.observation_space.spaces if k != "dt"]
        policy = AgentPolicy(agent, obs_keys, executor.horizon, chunked.action_dim)
        return cls(env, chunked, agent, policy, env_id, obs_mode)

    def run_episode(self, seed: int) -> tuple[dict[str, Any], TensorDictBase]:
        """One episode from ``seed``: its outcome record and its TensorDict (batch [T])."""
        td = self.env.reset(seed=int(seed))
        self.policy.seed = int(seed)
        max_queries = self.chunked.env.spec.max_episode_steps or 10_000
        rollout = self.env.rollout(max_steps=max_queries, policy=self.policy, auto_reset=False,
                                   tensordict=td, break_when_any_done=True)
        info = self.chunked.last_info
        dts = [dt for _, dt in self.chunked.episode_schedule]
        record = {
            "seed": int(seed),
            "success": bool(info["success"]),
            "steps": int(sum(e for e, _ in self.chunked.episode_schedule)),
            **schedule_stats(dts),
            "failure_tag": info.get("failure_tag"),
        }
        if "stage" in info:  # privileged progress at the end: how far a failed episode got
            record["stage"] = int(info["stage"])
        for key in ("task_id", "init_state"):  # which task and stored start (LIBERO's suites)
            if key in info:
                record[key] = int(info[key])
        if "perturbation" in self.chunked.reset_info:  # the episode's drawn perturbation parameters
            record["perturbation"] = self.chunked.reset_info["perturbation"]
        return record, rollout

    def trace(self, rollout: TensorDictBase):
        """The memory trace (``tfp_bench.memory_trace``) of the episode just run: (TensorDict,
        event names)."""
        return trace_of(rollout, self.chunked.episode_events, self.chunked.episode_schedule)

    def close(self) -> None:
        self.env.close()
        close = getattr(self.agent, "close", None)  # an agent holding a connection (RemoteAgent)
        if callable(close):
            close()
