"""Turning environment observations into model inputs: a flat state vector and
instruction token ids. One definition, used by training and by the agents."""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence

import numpy as np

# every env's low-dimensional and camera keys, in a fixed order; a track uses those it has
STATE_KEYS: tuple[str, ...] = ("proprio", "objects", "fixtures",                 # A1 tasks
                               "tcp_pose", "mugs", "ball", "ball_visible")       # ShellGameTouch
CAMERA_KEYS: tuple[str, ...] = ("front_rgb", "wrist_rgb", "base_rgb", "hand_rgb")
PAD, UNK = "<pad>", "<unk>"


def words(text: str) -> list[str]:
    return re.findall(r"[a-z0-9]+", text.lower())


def build_vocab(instructions: Sequence[str]) -> list[str]:
    """Token list: padding, unknown, then the instructions' words in sorted order."""
    return [PAD, UNK] + sorted({w for t in instructions for w in words(t)})


def tokenize(text: str, vocab: Sequence[str], length: int) -> np.ndarray:
    """(L,) int64 token ids, zero-padded; unknown words map to <unk>."""
    index = {w: i for i, w in enumerate(vocab)}
    ids = [index.get(w, 1) for w in words(text)][:length]
    return np.array(ids + [0] * (length - len(ids)), dtype=np.int64)


def flatten_state(obs: Mapping[str, np.ndarray], keys: Sequence[str]) -> np.ndarray:
    """(Do,) float32: the track's state keys flattened in ``keys`` order."""
    missing = [k for k in keys if k not in obs]
    if missing:
        raise ValueError(f"observation lacks {missing}; it has {sorted(obs)}")
    return np.concatenate([np.asarray(obs[k], dtype=np.float32).reshape(-1) for k in keys])
