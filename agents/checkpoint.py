"""Checkpoints of the learned agents: weights plus everything needed to rebuild and to
check them (config, env, track, feature layout, vocabulary, dataset hash, training log).

A checkpoint is read with ``torch.load(weights_only=True)``, so loading one runs no code
from the file. ``save_checkpoint`` records ``weights_sha256`` (:func:`weights_sha256` of
the state_dict) and ``load_checkpoint`` recomputes it: weights changed after saving (a
damaged download or disk, an edited file) are refused with a ValueError instead of being
evaluated. It is a check against damage, not a signature: whoever edits the weights on
purpose can record their new hash too. A checkpoint written before the hash was recorded
loads without the check.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import torch

from tfp_bench.core.io import claim_output
from tfp_bench.core.budgets import get_budget

FORMAT = "tfp-bench/checkpoint"
VERSION = 1
REQUIRED = ("format", "version", "agent", "policy_config", "env_id", "track", "state_keys", "camera_keys",
            "obs_dim", "vocab", "state_dict", "dataset_sha256", "train_config", "log")
DEFAULT_DIR = Path("checkpoints")


def default_path(agent: str, env_id: str, track: str, budget: str = "quick", seed: int = 0,
                 root: Path = DEFAULT_DIR) -> Path:
    """Where ``train`` puts, and ``eval``/``run`` look for, the weights of one training run:
    ``<root>/<env>__<track>__<agent>__<budget>__seed<seed>.pt`` (``root``: ``checkpoints``
    under the working directory by default). ``budget`` is a budget
    name, or ``<name>-<steps>steps`` when the optimiser steps were overridden
    (``budgets.budget_label``).

    Example:
        >>> default_path("tfp", "TFP/ObjectSwap-v0", "state", "large", 0).name
        'TFP_ObjectSwap-v0__state__tfp__large__seed0.pt'
    """
    return Path(root) / f"{env_id.replace('/', '_')}__{track}__{agent.replace(':', '_')}__{budget}__seed{int(seed)}.pt"


def legacy_path(agent: str, env_id: str, track: str, root: Path = DEFAULT_DIR) -> Path:
    """Where tfp-bench 0.1 put a checkpoint (no budget, no seed in the name)."""
    return Path(root) / f"{env_id.replace('/', '_')}__{track}__{agent}.pt"


def find_checkpoint(agent: str, env_id: str, track: str, budget: str = "quick", seed: int = 0,
                    root: Path = DEFAULT_DIR) -> Path:
    """The checkpoint path of a training run (``default_path``), converting a checkpoint
    left at its old, budget-less name (``legacy_path``) when that one was trained with
    exactly this budget's steps and this seed: it is renamed to the new name, which is
    returned whether it exists or not.
    """
    path = default_path(agent, env_id, track, budget, seed, root)
    old = legacy_path(agent, env_id, track, root)
    if path.exists() or not old.exists():
        return path
    try:
        ck = load_checkpoint(old, agent=agent, env_id=env_id, track=track)
    except ValueError:
        return path  # not ours to convert; the old file stays where it is
    cfg = ck["train_config"]
    if int(cfg["steps"]) == get_budget(budget).steps and int(cfg["seed"]) == int(seed):
        old.replace(path)
    return path


def weights_sha256(state_dict: dict[str, Any]) -> str:
    """sha256 of a state_dict's tensors, in sorted key order: for each tensor, its key,
    dtype and shape (as JSON) and then its raw bytes. ValueError if an entry is not a tensor.

    Example:
        >>> a = weights_sha256({"w": torch.zeros(2), "b": torch.ones(1)})
        >>> a == weights_sha256({"b": torch.ones(1), "w": torch.zeros(2)})  # key order is fixed
        True
        >>> a == weights_sha256({"w": torch.zeros(2, dtype=torch.float64), "b": torch.ones(1)})
        False
    """
    h = hashlib.sha256()
    for key in sorted(state_dict, key=str):
        t = state_dict[key]
        if not isinstance(key, str) or not isinstance(t, torch.Tensor):
            raise ValueError(f"state_dict entry {key!r} is not a named tensor (got {type(t).__name__})")
        t = t.detach().cpu().contiguous()
        h.update(json.dumps([key, str(t.dtype), list(t.shape)]).encode())
        h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes())
    return h.hexdigest()


def recipe(ck: dict[str, Any]) -> dict[str, Any]:
    """What a checkpoint was trained from: policy config, training config and dataset
    hash. A learned agent's results config is this (plus ``noise_scale`` where it is not
    1), so two checkpoints of one recipe give results of one config hash."""
    return {"policy": ck["policy_config"], "train": ck["train_config"], "dataset_sha256": ck["dataset_sha256"]}


def is_checkpoint(path: str | Path) -> bool:
    """Whether file ``path`` is a checkpoint this tool wrote (loads without pickle, our
    ``format``)."""
    path = Path(path)
    if not path.is_file() or path.is_symlink():
        return False
    try:
        ck = torch.load(path, map_location="cpu", weights_only=True)
    except Exception:  # noqa: BLE001  (whatever else the file is, it is not ours)
        return False
    return isinstance(ck, dict) and ck.get("format") == FORMAT


def claim_checkpoint(path: str | Path, replace: bool = False) -> Path:
    """``path`` as a checkpoint file to write (``core.io.claim_output``), or ValueError:
    an existing checkpoint only with ``replace``, any other file never."""
    if Path(path).is_dir():
        raise ValueError(f"{path} is a folder; give the checkpoint's file path")
    return claim_output(path, "checkpoint", is_checkpoint, replace)


def save_checkpoint(path: str | Path, payload: dict[str, Any]) -> Path:
    """Write ``payload`` (the ``REQUIRED`` keys but format and version) atomically to
    ``path``, with the format, version and ``weights_sha256`` of its state_dict."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    record = {"format": FORMAT, "version": VERSION, **payload}
    if "state_dict" in payload:
        record["weights_sha256"] = weights_sha256(payload["state_dict"])
    torch.save(record, tmp)
    tmp.replace(path)
    return path


def load_checkpoint(path: str | Path, *, agent: str | None = None, env_id: str | None = None,
                    track: str | None = None) -> dict[str, Any]:
    """Load and check a checkpoint; ValueError says which file and why it is unusable."""
    path = Path(path)
    if not path.exists():
        raise ValueError(f"checkpoint {path} does not exist")
    try:
        ck = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # truncated, not a torch file, tampered
        raise ValueError(f"corrupt checkpoint {path}: cannot be read ({type(exc).__name__}: {exc})") from exc
    if not isinstance(ck, dict) or ck.get("format") != FORMAT:
        raise ValueError(f"corrupt checkpoint {path}: not a tfp-bench checkpoint")
    missing = [k for k in REQUIRED if k not in ck]
    if missing:
        raise ValueError(f"corrupt checkpoint {path}: missing {', '.join(missing)}")
    if not isinstance(ck["state_dict"], dict):
        raise ValueError(f"corrupt checkpoint {path}: state_dict is a {type(ck['state_dict']).__name__}, not a dict")
    try:
        actual = weights_sha256(ck["state_dict"])
    except ValueError as exc:
        raise ValueError(f"corrupt checkpoint {path}: {exc}") from exc
    if "weights_sha256" in ck and ck["weights_sha256"] != actual:  # absent: written before it was recorded
        raise ValueError(f"corrupt checkpoint {path}: weights do not match their recorded sha256: "
                         f"the file was modified or damaged")
    if ck["version"] != VERSION:
        raise ValueError(f"checkpoint {path} has version {ck['version']}, this tfp-bench reads {VERSION}")
    if agent is not None and ck["agent"] != agent:
        raise ValueError(f"checkpoint {path} holds agent {ck['agent']!r}, not {agent!r}")
    if env_id is not None and ck["env_id"] != env_id:
        raise ValueError(f"checkpoint {path} was trained on {ck['env_id']}, cannot run on {env_id}")
    if track is not None and ck["track"] != track:
        raise ValueError(f"checkpoint {path} was trained on the {ck['track']!r} track, cannot run on {track!r}")
    return ck
