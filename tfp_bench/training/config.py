"""The typed training settings of the learned agents (no torch import: the CLI reads its
defaults from here)."""

from __future__ import annotations

from dataclasses import dataclass

MODES: tuple[str, ...] = ("eatb", "shuffled", "full-episode")
#: TrainConfig fields that change what training logs, not what it computes: two trainings
#: that differ only in these give the same weights (no random stream reads them)
LOG_ONLY_FIELDS: tuple[str, ...] = ("log_every",)


@dataclass(frozen=True)
class TrainConfig:
    """Training settings.

    Attributes:
        steps: optimiser steps.
        batch_episodes: B, active episodes per step.
        unroll: K, consecutive chunks per episode per step.
        lr: AdamW learning rate (cosine-decayed to 10%).
        weight_decay: AdamW weight decay.
        grad_clip: gradient-norm clip.
        mode: one of ``MODES``.
        seed: seeds parameters, episode sampling and flow noise.
        log_every: steps between log entries.
        image_shift: random-shift augmentation of camera images, camera tracks only: each
            training image is padded by this many pixels (edge values) and cropped back at
            a random offset (DrQ's augmentation); 0 turns it off. Left out of a state
            checkpoint's ``train_config``, so state hashes stay what they were.
    """

    steps: int = 3000
    batch_episodes: int = 32
    unroll: int = 8
    lr: float = 5e-4
    weight_decay: float = 1e-4
    grad_clip: float = 1.0
    mode: str = "eatb"
    seed: int = 0
    log_every: int = 100
    image_shift: int = 4

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"TrainConfig.mode: unknown {self.mode!r}; valid: {', '.join(MODES)}")
        if self.image_shift < 0:
            raise ValueError(f"TrainConfig.image_shift must be >= 0, got {self.image_shift}")
        for name in ("steps", "batch_episodes", "unroll", "log_every"):
            if getattr(self, name) < 1:
                raise ValueError(f"TrainConfig.{name} must be >= 1, got {getattr(self, name)}")
        if self.lr <= 0:
            raise ValueError(f"TrainConfig.lr must be > 0, got {self.lr}")
