"""One run, typed and resolved once: which agent (with its options), on which env and track,
under which executor schedule and perturbation, and where everything it reads and writes
lives. Every command that runs an agent (``run``, ``eval``, ``train``, ``serve``, sweeps)
builds a :class:`RunSpec` first, so a wrong name, flag or combination fails before any work
starts, with the same message wherever it is built.

Example:
    >>> spec = RunSpec.resolve("tfp", "TFP/ObjectSwap-v0", schedule="random", train_seed=2)
    >>> spec.agent.budget, spec.run_dir().name
    ('standard', 'tfp__TFP_ObjectSwap-v0__state__random__standard__seed2')
    >>> spec.checkpoint_path().name
    'TFP_ObjectSwap-v0__state__tfp__standard__seed2.pt'
    >>> RunSpec.resolve("oracle", "TFP/ObjectSwap-v0", budget="large")
    Traceback (most recent call last):
    ...
    ValueError: --budget/--train-seed given, but agent 'oracle' is not a built-in learned agent (they name the checkpoint `tfp-bench train` wrote)
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from tfp_bench.agents.checkpoint import find_checkpoint
from tfp_bench.agents.memory import spec_from_target
from tfp_bench.agents.registry import check_agent_class, is_learned, resolve_agent
from tfp_bench.core.budgets import DEFAULT_BUDGET, canonical_budget, get_budget
from tfp_bench.envs import check_obs_mode, task_spec
from tfp_bench.envs.perturbation import parse_perturbation
from tfp_bench.harness.eval_config import EvalConfig
from tfp_bench.harness.executor import ExecutorConfig
from tfp_bench.pipeline.outputs import Outputs
from tfp_bench.training.config import TrainConfig

#: what a command runs on when no env is given: the task where a belief in physical time is
#: what succeeds under irregular queries, so that ``tfp-bench run --agent tfp`` on its
#: defaults shows memory at work in minutes
DEFAULT_ENV = "TFP/OccludedIntercept-v0"
DEFAULT_TRAIN_SEED = TrainConfig().seed


@dataclass(frozen=True)
class AgentSpec:
    """An agent as a run names it, checked once.

    Attributes:
        name: a registered agent, or ``package.module:Class`` (an Agent class, or a memory,
            which makes the learned agent of that memory).
        learned: whether it is a learned agent (trained by ``tfp-bench train``).
        checkpoint: weights given explicitly ("" for a learned agent: the checkpoint of
            ``budget`` and ``train_seed`` under the outputs' ``checkpoints/``).
        budget: the training budget (learned agents only; None otherwise).
        train_seed: the training seed (learned agents only).
        noise_scale: the flow sampler's initial noise scale (learned agents; None: 1).
        remote: the policy server's ``ws://host:port`` (the ``remote`` agent only).
        remote_timeout: seconds to wait for that server (None: the client's default).
    """

    name: str
    learned: bool
    checkpoint: str = ""
    budget: str | None = None
    train_seed: int = DEFAULT_TRAIN_SEED
    noise_scale: float | None = None
    remote: str = ""
    remote_timeout: float | None = None

    @classmethod
    def resolve(cls, name: str, *, checkpoint: str = "", budget: str | None = None, train_seed: int | None = None,
                noise_scale: float | None = None, remote: str = "", remote_timeout: float | None = None) -> AgentSpec:
        """Check an agent and its options (ValueError naming the flag that does not fit).

        A flag the agent has no use for is an error, not silently ignored."""
        if not name:
            raise ValueError("give --agent NAME (see `tfp-bench list`) or --memory package.module:Class")
        agent_class = check_agent_class(name, resolve_agent(name))  # an unknown name lists the valid ones
        learned = is_learned(name)
        if checkpoint and not agent_class.uses_checkpoint:
            raise ValueError(f"--checkpoint given, but agent {name!r} loads no checkpoint (its class sets "
                             "uses_checkpoint = False)")
        if not learned:
            if budget is not None or (train_seed is not None and train_seed != DEFAULT_TRAIN_SEED):
                raise ValueError(f"--budget/--train-seed given, but agent {name!r} is not a built-in learned agent "
                                 "(they name the checkpoint `tfp-bench train` wrote)")
            if noise_scale is not None:
                raise ValueError(f"--noise-scale given, but agent {name!r} is not a built-in learned agent (it "
                                 "scales their flow sampling noise)")
        else:
            budget = canonical_budget(budget or DEFAULT_BUDGET)
        if noise_scale is not None and not 0.0 <= float(noise_scale) < float("inf"):
            raise ValueError(f"--noise-scale must be a finite number >= 0, got {noise_scale!r}")
        if name != "remote":
            if remote or remote_timeout is not None:
                raise ValueError(f"--remote and --remote-timeout are for --agent remote, got --agent {name!r}")
        elif not remote:
            raise ValueError("--agent remote needs --remote ws://host:port (a running `tfp-bench serve`)")
        return cls(name, learned, checkpoint, budget, DEFAULT_TRAIN_SEED if train_seed is None else int(train_seed),
                   None if noise_scale is None else float(noise_scale), remote,
                   None if remote_timeout is None else float(remote_timeout))

    def lookup_options(self, checkpoints: Path) -> dict[str, Any]:
        """Agent options that find the weights once the env and track are known (a policy
        server learns them from each client): the explicit checkpoint, or the budget,
        training seed and checkpoint folder (``LearnedAgent``'s look-up)."""
        out: dict[str, Any] = {}
        if self.checkpoint:
            out["checkpoint"] = self.checkpoint
        elif self.learned:
            out.update(budget=self.budget, train_seed=self.train_seed, checkpoint_dir=str(checkpoints))
        if self.noise_scale is not None:
            out["noise_scale"] = self.noise_scale
        return out

    def training(self) -> str | None:
        """The training part of a run folder's name (``<budget>__seed<k>[__noise<s>]``); None
        for an agent that is not trained here."""
        if not self.learned:
            return None
        return f"{self.budget}__seed{self.train_seed}" + ("" if self.noise_scale is None
                                                          else f"__noise{self.noise_scale:g}")


def agent_or_memory(agent: str, memory: str, default: str = "") -> str:
    """The agent a command runs: ``agent``, or the learned agent of the memory target
    ``memory`` (``--memory package.module:Class``); ValueError for both or neither."""
    if not memory:
        if not agent:
            raise ValueError("give --agent NAME (see `tfp-bench list`) or --memory package.module:Class")
        return agent
    if agent and agent != default:
        raise ValueError(f"give --agent or --memory, not both (got --agent {agent!r} and --memory {memory!r})")
    try:
        spec_from_target(memory)
    except ValueError as exc:
        raise ValueError(f"--memory: {exc}") from exc
    return memory


def perturbation_conditions(values: list[str] | tuple[str, ...] | None) -> list[str | None]:
    """The conditions of ``--perturb`` (each ``DIM:LEVEL`` or a comma list of them), in
    order, duplicates dropped; ``[None]`` (clean) when none is given."""
    out: list[str | None] = []
    for value in values or []:
        for part in value.split(","):
            try:
                name = parse_perturbation(part.strip()).name
            except ValueError as exc:
                raise ValueError(f"--perturb: {exc}") from exc
            if name not in out:
                out.append(name)
    return out or [None]


@dataclass(frozen=True)
class RunSpec:
    """One agent on one env, track, schedule and perturbation, with the outputs base it
    reads and writes under. Built by :meth:`resolve`, which checks every part.

    Attributes:
        agent: the agent and its options.
        env_id, track: the task and its obs mode.
        executor: the shared executor's settings (schedule, H, E_min).
        perturbation: ``"dim:level"``, or None for the clean benchmark.
        outputs: the base folder of data/, checkpoints/, runs/ and leaderboards/.
    """

    agent: AgentSpec
    env_id: str = DEFAULT_ENV
    track: str = "state"
    executor: ExecutorConfig = field(default_factory=ExecutorConfig)
    perturbation: str | None = None
    outputs: Outputs = field(default_factory=Outputs)

    @classmethod
    def resolve(cls, agent: str | AgentSpec, env_id: str = DEFAULT_ENV, track: str = "state",
                schedule: str | None = None, *, horizon: int | None = None, e_min: int | None = None,
                perturbation: str | None = None, outputs: Outputs | str | Path | None = None,
                **agent_options: Any) -> RunSpec:
        """A checked run spec (ValueError saying what is wrong). ``agent_options`` are
        :meth:`AgentSpec.resolve`'s (checkpoint, budget, train_seed, noise_scale, remote,
        remote_timeout)."""
        check_obs_mode(env_id, track)
        a = agent if isinstance(agent, AgentSpec) else AgentSpec.resolve(agent, **agent_options)
        defaults = ExecutorConfig()
        executor = ExecutorConfig(schedule=schedule or defaults.schedule, horizon=horizon or defaults.horizon,
                                  e_min=e_min or defaults.e_min)
        p = parse_perturbation(perturbation)
        base = outputs if isinstance(outputs, Outputs) else Outputs(Path(outputs or "."))
        return cls(a, env_id, track, executor, None if p is None else p.name, base)

    def under(self, perturbation: str | None) -> RunSpec:
        """The same run under another perturbation (None: clean)."""
        p = parse_perturbation(perturbation)
        return replace(self, perturbation=None if p is None else p.name)

    @property
    def schedule(self) -> str:
        return self.executor.schedule

    def checkpoint_path(self) -> Path | None:
        """The weights a learned agent loads (given, or the one ``train`` writes for the
        budget and training seed); the explicit checkpoint of another agent; else None."""
        if self.agent.checkpoint:
            return Path(self.agent.checkpoint)
        if not self.agent.learned:
            return None
        return find_checkpoint(self.agent.name, self.env_id, self.track, self.agent.budget,
                               self.agent.train_seed, self.outputs.checkpoints)

    def demo_schedule(self) -> str:
        """The schedule the task's demonstrations are collected under."""
        return task_spec(self.env_id).demo_schedule

    def demo_noise(self) -> float:
        """The DART noise of the budget's demonstrations: the task's ``demo_noise`` when the
        budget injects noise, else 0."""
        return task_spec(self.env_id).demo_noise if get_budget(self.agent.budget).inject_noise else 0.0

    def dataset_dir(self) -> Path:
        """Where the budget's demonstrations are (collected if missing) for a learned agent."""
        if not self.agent.learned:
            raise ValueError(f"agent {self.agent.name!r} is not trained here: it has no demonstration set")
        return self.outputs.dataset_dir(self.env_id, self.track, self.demo_schedule(),
                                        get_budget(self.agent.budget).demos, self.demo_noise())

    def run_dir(self) -> Path:
        """The run folder its evaluation writes: ``runs/<agent>__<env>__<track>__<schedule>``,
        then ``__<budget>__seed<k>`` for a learned agent and ``__<dim>-<level>`` when
        perturbed."""
        path = self.outputs.run_dir(self.agent.name, self.env_id, self.track, self.schedule, self.agent.training())
        return path if self.perturbation is None else path.with_name(
            f"{path.name}__{self.perturbation.replace(':', '-')}")

    def agent_options(self) -> dict[str, Any]:
        """What the agent's context carries (``AgentContext.options``): its weights, its
        noise scale, its server."""
        out: dict[str, Any] = {}
        path = self.checkpoint_path()
        if path is not None:
            out["checkpoint"] = str(path)
        if self.agent.noise_scale is not None:
            out["noise_scale"] = self.agent.noise_scale
        if self.agent.remote:
            out["remote"] = self.agent.remote
            if self.agent.remote_timeout is not None:
                out["timeout"] = self.agent.remote_timeout
        return out

    def eval_config(self, episodes: int = EvalConfig.episodes, workers: int = EvalConfig.workers,
                    record_memory: bool = False, video: int = 0) -> EvalConfig:
        """The evaluation of this run."""
        return EvalConfig(env_id=self.env_id, agent=self.agent.name, track=self.track, episodes=episodes,
                          executor=self.executor, workers=workers, agent_options=self.agent_options(),
                          perturbation=self.perturbation, record_memory=record_memory, video=video)

    def argv(self) -> tuple[str, ...]:
        """The ``tfp-bench run`` arguments that give this run (for logs and ``--dry-run``)."""
        out = ["--agent", self.agent.name, "--env", self.env_id, "--track", self.track, "--schedule", self.schedule]
        if self.agent.learned:
            out += ["--budget", str(self.agent.budget), "--train-seed", str(self.agent.train_seed)]
        if self.agent.noise_scale is not None:
            out += ["--noise-scale", f"{self.agent.noise_scale:g}"]
        if self.agent.checkpoint:
            out += ["--checkpoint", self.agent.checkpoint]
        if self.perturbation:
            out += ["--perturb", self.perturbation]
        return tuple(out)
