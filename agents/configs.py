"""Typed, frozen configs of the memory agents: one shared architecture, the memory swapped."""

from __future__ import annotations

from dataclasses import asdict, dataclass

from .memory import MEMORIES, memory_names, memory_spec

#: the built-in learned agents: one per row of ``memory.MEMORIES``
AGENT_NAMES: tuple[str, ...] = tuple(MEMORIES)
#: the camera encoders ``model.image_cnn`` builds
IMAGE_ENCODERS: tuple[str, ...] = ("pool", "keypoints")


@dataclass(frozen=True)
class PolicyConfig:
    """The policy: observation encoder -> memory -> AdaLN flow-matching chunk decoder.

    Attributes:
        memory: a memory name (``memory.memory_spec``: a key of ``MEMORIES``, a plugin's
            name or a ``package.module:Class`` target); the agent's name selects it.
        d_h: belief size (256 as in the paper; 0 for a memory that is not stateful,
            ``reactive``).
        d_x: observation summary size.
        enc_hidden: hidden width of the state MLP.
        instr_dim: instruction token embedding size.
        dec_width: decoder width.
        dec_blocks: AdaLN residual blocks in the decoder.
        horizon: H, chunk length.
        action_dim: Da.
        euler_steps: flow integration steps at sampling time.
        nominal_dt: the constant step of ``tfp-no-dt`` and S4D's fixed step (s).
        max_tokens: instruction length in tokens (longer is truncated).
        relative_actions: predict the arm targets of a chunk relative to the current joint
            positions (the first ``arm_dims`` entries of the state), added back when
            sampling; the gripper command stays absolute.
        arm_dims: number of arm joints at the front of both the action and the state.
        image_encoder: each camera's CNN, ``keypoints`` (spatial softmax) or ``pool``
            (``model.image_cnn``); camera tracks only: training leaves it out of a state
            checkpoint's config, whose hash stays what it was before the field existed.
    """

    memory: str = "tfp"
    d_h: int = 256
    d_x: int = 256
    enc_hidden: int = 256
    instr_dim: int = 32
    dec_width: int = 256
    dec_blocks: int = 3
    horizon: int = 10
    action_dim: int = 7
    euler_steps: int = 10
    nominal_dt: float = 0.5
    max_tokens: int = 12
    relative_actions: bool = True
    arm_dims: int = 6
    image_encoder: str = "keypoints"

    def __post_init__(self) -> None:
        try:
            memory_spec(self.memory)
        except ValueError as exc:
            raise ValueError(f"PolicyConfig.memory: {exc}") from exc
        for name in ("d_x", "enc_hidden", "instr_dim", "dec_width", "dec_blocks", "horizon", "action_dim",
                     "euler_steps", "max_tokens"):
            if getattr(self, name) < 1:
                raise ValueError(f"PolicyConfig.{name} must be >= 1, got {getattr(self, name)}")
        stateful = memory_spec(self.memory).stateful
        if not stateful and self.d_h != 0:
            raise ValueError(f"PolicyConfig.d_h must be 0 for the memoryless {self.memory!r} agent, got {self.d_h}")
        if stateful and self.d_h < 2:
            raise ValueError(f"PolicyConfig.d_h must be >= 2 for memory {self.memory!r}, got {self.d_h}")
        if self.image_encoder not in IMAGE_ENCODERS:
            raise ValueError(f"PolicyConfig.image_encoder: unknown {self.image_encoder!r}; "
                             f"valid: {', '.join(IMAGE_ENCODERS)}")
        if self.nominal_dt <= 0:
            raise ValueError(f"PolicyConfig.nominal_dt must be > 0, got {self.nominal_dt}")

    def to_dict(self) -> dict:
        return asdict(self)


def config_for(agent: str, **overrides) -> PolicyConfig:
    """The PolicyConfig of a named learned agent (a memory name of ``memory.memory_spec``)."""
    try:
        memory_spec(agent)
    except ValueError as exc:
        if ":" in agent:  # a target that does not load: its own message says why
            raise
        raise ValueError(f"unknown agent {agent!r}; valid memory agents: {', '.join(memory_names())} "
                         "(or a memory's 'package.module:Class')") from exc
    base: dict = {"memory": agent}
    if not memory_spec(agent).stateful:
        base["d_h"] = 0
    base.update(overrides)
    return PolicyConfig(**base)
