"""Turning environment observations into model inputs: a flat state vector and
instruction token ids. One definition, used by training and by the agents."""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence

import numpy as np

# every env's low-dimensional and camera keys, in a fixed order; a track uses those it has
STATE_KEYS: tuple[str, ...] = ("proprio", "objects", "fixtures",                 # A1 tasks
                               "tcp_pose", "mugs", "ball", "ball_visible",       # ShellGameTouch
                               "tcp_command")                                    # A1 v1, ee_delta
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


def flatten_state(obs: Mapping[str, np.ndarray], keys: Sequence[str], batch_dims: int = 0) -> np.ndarray:
    """(*B, Do) float32: the track's state keys flattened in ``keys`` order, then, where
    ``keys`` hold ``tcp_pose`` and ``objects`` (the A1 v1 tasks), the gripper-centred
    positions ManiSkill's observations also carry (``tcp_to_obj_pos``): each object row's
    position minus the TCP position (zero for occluded rows) and, with ``fixtures``, each
    fixture's. They are the same information in the frame a grasp is made in, where
    millimetres matter. ``batch_dims``: number of leading batch dims of every entry.

    Example:
        >>> obs = {"tcp_pose": np.array([0.1, 0.0, 0.2, 0.0]),
        ...        "objects": np.array([[0.3, 0.1, 0.02, 1, 0, 0, 0, 1.0]])}
        >>> [round(float(v), 2) for v in flatten_state(obs, ["tcp_pose", "objects"])[-3:]]
        [0.2, 0.1, -0.18]
    """
    missing = [k for k in keys if k not in obs]
    if missing:
        raise ValueError(f"observation lacks {missing}; it has {sorted(obs)}")
    arrays = {k: np.asarray(obs[k], dtype=np.float32) for k in keys}
    batch = next(iter(arrays.values())).shape[:batch_dims] if arrays else ()
    parts = [arrays[k].reshape(*batch, -1) for k in keys]
    if "tcp_pose" in arrays and "objects" in arrays:
        tcp = arrays["tcp_pose"][..., None, :3]
        objects = arrays["objects"]
        parts.append(((objects[..., :3] - tcp) * objects[..., 7:8]).reshape(*batch, -1))
        if "fixtures" in arrays:
            parts.append((arrays["fixtures"][..., :3] - tcp).reshape(*batch, -1))
    return np.concatenate(parts, axis=-1)
