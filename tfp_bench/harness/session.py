"""The TorchRL side of evaluation: a task wrapped as a TorchRL env whose every step is one
policy query through the shared executor (:func:`make_env`), an agent wrapped as a
TensorDict module (:class:`AgentPolicy`), and one episode as a TensorDict.

:meth:`Session.run_episode` runs the episode in a loop of its own over the executor and
builds the episode's TensorDict once, at its end, where TorchRL's ``rollout`` builds,
validates and copies TensorDicts at every query: the same episode and the same entries
as ``make_env(...)[0].rollout(policy=AgentPolicy(...))`` (a test compares the two), at
a fraction of the per-query cost (``benchmarks/harness_throughput.py``).

Keys of an episode TensorDict (batch [T], T = queries): the observation keys of the
track (``instruction`` as non-tensor data), ``dt`` (1,), ``is_init`` (1,), ``action``
(H, Da) the full chunk the agent returned, ``memory`` (d_h,) when the agent exposes one,
privileged ``stage``/``success`` at the query, the agent's ``introspect`` entries when
it records them, and under ``next``: ``executed``, ``planned``, ``reward`` (1,),
``terminated``/``truncated``/``done`` (1,) and the privileged ``stage``/``success``
after the chunk.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.data import Composite, Unbounded
from torchrl.envs import GymWrapper, InitTracker, TransformedEnv
from torchrl.envs.libs.gym import default_info_dict_reader

import tfp_bench  # noqa: F401  (registers the envs)
from tfp_bench.agents.base import Agent, AgentContext, AgentError
from tfp_bench.agents.registry import make_agent
from tfp_bench.core.seeds import EpisodeRng
from tfp_bench.envs import check_obs_mode, track_env_kwargs
from tfp_bench.harness.demo_noise import DemoNoise, check_demo_noise
from tfp_bench.harness.executor import ChunkExecutor, ExecutorConfig, check_chunk, schedule_stats
from tfp_bench.harness.memory_trace import INTROSPECT_KEY, trace_of

INFO_SPEC = Composite(
    executed=Unbounded(shape=(), dtype=torch.int64),
    planned=Unbounded(shape=(), dtype=torch.int64),
    success=Unbounded(shape=(), dtype=torch.bool),
    stage=Unbounded(shape=(), dtype=torch.int64),
)


def make_env(env_id: str, obs_mode: str, executor: ExecutorConfig,
             perturbation: str | None = None, render: bool = False,
             demo_noise: float = 0.0) -> tuple[TransformedEnv, ChunkExecutor]:
    """The TorchRL env (one step = one query) and the executor wrapper inside it;
    ``perturbation`` (``"dim:level"``) is passed to the env; ``render`` makes it with
    ``render_mode="rgb_array"`` (for videos); ``demo_noise`` > 0 perturbs every executed
    action under the executor (:class:`~tfp_bench.harness.demo_noise.DemoNoise`, for
    demonstrations only)."""
    check_obs_mode(env_id, obs_mode)  # an unknown env id fails here too, listing the valid ones
    kwargs = track_env_kwargs(env_id, obs_mode)
    if perturbation is not None:
        kwargs["perturbation"] = perturbation
    if render:
        kwargs["render_mode"] = "rgb_array"
    env = gym.make(env_id, obs_mode=obs_mode, **kwargs)
    if check_demo_noise(demo_noise) > 0:
        env = DemoNoise(env, demo_noise, executor.arm_dims)
    chunked = ChunkExecutor(env, executor)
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
    """An :class:`~tfp_bench.agents.base.Agent` as a TensorDict module (batch size 1).

    Reads the track's observation keys, ``dt`` and ``is_init``; on ``is_init`` it resets
    the agent with the episode's streams (``self.episode_rng``, set by the harness from the
    episode seed, which the agent never sees) so recurrent state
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
        self.episode_rng = EpisodeRng.of_episode(0)

    def query(self, obs: dict[str, Any], dt: float, is_init: bool
              ) -> tuple[np.ndarray, np.ndarray | None, dict[str, np.ndarray]]:
        """One query of the agent: reset it on ``is_init``, then its checked chunk (H, Da),
        its memory state (or None) and its introspection ({} unless it records one).
        ``obs`` holds the track's keys, ``instruction`` as a string."""
        if is_init:
            self.agent.reset(self.episode_rng)
        chunk = check_chunk(self.agent.act(obs, dt, obs["instruction"]), self.horizon, self.action_dim,
                            source=f"the chunk returned by agent {self.agent.name!r}", error=AgentError)
        mem = self.agent.memory_state()
        intro = self.agent.introspection() if self.agent.record_introspection else {}
        return chunk, (None if mem is None else np.asarray(mem)), intro

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        obs = {k: td.get(k).numpy() for k in self.obs_keys if k != "instruction"}
        instruction = td.get("instruction")
        obs["instruction"] = instruction if isinstance(instruction, str) else str(getattr(instruction, "data", instruction))
        chunk, mem, intro = self.query(obs, float(td.get("dt").item()), bool(td.get("is_init").item()))
        td.set("action", torch.as_tensor(chunk, dtype=torch.float32))
        if mem is not None:
            td.set("memory", torch.as_tensor(mem, dtype=torch.float32))
        for key, value in intro.items():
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
    #: mixed into the agent's streams (0: the published streams of each seed, so that a
    #: results file replays; fresh-seed verification draws one nobody knows)
    salt: int = 0

    @classmethod
    def build(cls, env_id: str, obs_mode: str, agent_name: str, executor: ExecutorConfig,
              agent_options: dict[str, Any] | None = None, perturbation: str | None = None,
              record_memory: bool = False, render: bool = False, demo_noise: float = 0.0) -> Session:
        """``record_memory``: the agent records its introspection at every query
        (:meth:`trace` then builds the episode's memory trace); ``render``: the env can
        render frames for videos (``ChunkExecutor.film``); ``demo_noise``: see
        :func:`make_env`."""
        env, chunked = make_env(env_id, obs_mode, executor, perturbation, render, demo_noise)
        agent = make_agent(agent_name, agent_context(env_id, obs_mode, chunked, agent_options))
        if agent.privileged:
            agent.bind_env(chunked)
        agent.record_introspection = bool(record_memory)
        obs_keys = [k for k in chunked.observation_space.spaces if k != "dt"]
        policy = AgentPolicy(agent, obs_keys, executor.horizon, chunked.action_dim)
        return cls(env, chunked, agent, policy, env_id, obs_mode)

    def run_episode(self, seed: int) -> tuple[dict[str, Any], TensorDictBase]:
        """One episode from ``seed``: its outcome record and its TensorDict (batch [T], the
        keys of the module docstring)."""
        rollout = self._rollout(int(seed))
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

    def _rollout(self, seed: int) -> TensorDict:
        """The episode's queries through the executor, gathered as arrays and stacked into
        one TensorDict at the end; it stops at the first terminated or truncated chunk,
        or after the env's step limit in queries (as the TorchRL rollout does)."""
        obs, info = self.chunked.reset(seed=seed)
        self.policy.episode_rng = EpisodeRng.of_episode(seed, salt=self.salt, privileged=self.agent.privileged)
        max_queries = self.chunked.env.spec.max_episode_steps or 10_000
        keys = [k for k in self.policy.obs_keys if k != "instruction"]
        instruction = obs.get("instruction")
        root: dict[str, list] = {k: [] for k in (*keys, *_ROOT_ENTRIES)}
        nxt: dict[str, list] = {k: [] for k in _NEXT_ENTRIES}
        memory: list[np.ndarray] = []
        intro: dict[str, list] = {}
        for q in range(max_queries):
            chunk, mem, extra = self.policy.query(obs, float(obs["dt"][0]), q == 0)
            for k in keys:
                root[k].append(obs[k])
            root["dt"].append(obs["dt"])
            root["is_init"].append(q == 0)
            root["action"].append(chunk)
            root["stage"].append(info.get("stage", 0))
            root["success"].append(info.get("success", False))
            if mem is not None:
                memory.append(mem)
            for k, v in extra.items():
                intro.setdefault(k, []).append(np.asarray(v))
            obs, reward, terminated, truncated, info = self.chunked.step(chunk)
            for k, v in (("executed", info["executed"]), ("planned", info["planned"]), ("reward", reward),
                         ("terminated", terminated), ("truncated", truncated),
                         ("stage", info.get("stage", 0)), ("success", info.get("success", False))):
                nxt[k].append(v)
            if terminated or truncated:
                break
        return _episode_tensordict(root, nxt, memory, intro, instruction)

    def trace(self, rollout: TensorDictBase):
        """The memory trace (``tfp_bench.harness.memory_trace``) of the episode just run: (TensorDict,
        event names)."""
        return trace_of(rollout, self.chunked.episode_events, self.chunked.episode_schedule)

    def close(self) -> None:
        self.env.close()
        close = getattr(self.agent, "close", None)  # an agent holding a connection (RemoteAgent)
        if callable(close):
            close()


#: dtype and per-query shape (None: as stacked) of the episode TensorDict's fixed entries,
#: as TorchRL's GymWrapper gives them; observation entries keep their own dtype
_ROOT_ENTRIES: dict[str, tuple[torch.dtype, tuple[int, ...] | None]] = {
    "dt": (torch.float32, None), "is_init": (torch.bool, (1,)), "action": (torch.float32, None),
    "stage": (torch.int64, ()), "success": (torch.bool, ())}
_NEXT_ENTRIES: dict[str, tuple[torch.dtype, tuple[int, ...] | None]] = {
    "executed": (torch.int64, ()), "planned": (torch.int64, ()), "reward": (torch.float32, (1,)),
    "terminated": (torch.bool, (1,)), "truncated": (torch.bool, (1,)), "stage": (torch.int64, ()),
    "success": (torch.bool, ())}


def _episode_tensordict(root: dict[str, list], nxt: dict[str, list], memory: list[np.ndarray],
                        intro: dict[str, list], instruction: Any) -> TensorDict:
    """The episode's per-query lists as one TensorDict (batch [T]), with the dtypes and
    shapes TorchRL's GymWrapper gives the same entries (``_ROOT_ENTRIES``, ``_NEXT_ENTRIES``)."""
    t = len(root["dt"])

    def stack(values: list, dtype: torch.dtype | None = None, shape: tuple[int, ...] | None = None) -> torch.Tensor:
        out = torch.as_tensor(np.stack([np.asarray(v) for v in values]), dtype=dtype)
        return out if shape is None else out.reshape(t, *shape)

    data: dict[str, Any] = {k: stack(v, *_ROOT_ENTRIES.get(k, (None, None))) for k, v in root.items()}
    if memory:
        data["memory"] = stack(memory, torch.float32)
    if intro:
        data[INTROSPECT_KEY] = {k: stack(v, torch.float32) for k, v in intro.items()}
    after = {k: stack(nxt[k], *spec) for k, spec in _NEXT_ENTRIES.items()}
    after["done"] = after["terminated"] | after["truncated"]
    data["next"] = after
    td = TensorDict(data, batch_size=[t])
    if instruction is not None:
        if isinstance(instruction, str):
            td.set_non_tensor("instruction", instruction)
        else:
            td.set("instruction", torch.as_tensor(np.asarray(instruction))[None].expand(t, *np.shape(instruction)).clone())
    return td
