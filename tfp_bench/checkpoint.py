"""Checkpoints of the learned agents: weights plus everything needed to rebuild and to
check them (config, env, track, feature layout, vocabulary, dataset hash, training log)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch

FORMAT = "tfp-bench/checkpoint"
VERSION = 1
REQUIRED = ("format", "version", "agent", "policy_config", "env_id", "track", "state_keys", "camera_keys",
            "obs_dim", "vocab", "state_dict", "dataset_sha256", "train_config", "log")
DEFAULT_DIR = Path("checkpoints")


def default_path(agent: str, env_id: str, track: str, budget: str = "quick", seed: int = 0) -> Path:
    """Where ``train`` puts, and ``eval``/``run`` look for, the weights of one training run:
    ``checkpoints/<env>__<track>__<agent>__<budget>__seed<seed>.pt``. ``budget`` is a budget
    name, or ``<name>-<steps>steps`` when the optimiser steps were overridden
    (``budgets.budget_label``).

    Example:
        >>> default_path("tfp", "TFP/ObjectSwap-v0", "state", "large", 0).name
        'TFP_ObjectSwap-v0__state__tfp__large__seed0.pt'
    """
    return DEFAULT_DIR / f"{env_id.replace('/', '_')}__{track}__{agent}__{budget}__seed{int(seed)}.pt"


def legacy_path(agent: str, env_id: str, track: str) -> Path:
    """Where tfp-bench 0.1 put a checkpoint (no budget, no seed in the name)."""
    return DEFAULT_DIR / f"{env_id.replace('/', '_')}__{track}__{agent}.pt"


def find_checkpoint(agent: str, env_id: str, track: str, budget: str = "quick", seed: int = 0) -> Path:
    """The checkpoint path of a training run (``default_path``), converting a checkpoint
    left at its old, budget-less name (``legacy_path``) when that one was trained with
    exactly this budget's steps and this seed: it is renamed to the new name, which is
    returned whether it exists or not.
    """
    from tfp_bench.budgets import get_budget

    path = default_path(agent, env_id, track, budget, seed)
    old = legacy_path(agent, env_id, track)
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


def save_checkpoint(path: str | Path, payload: dict[str, Any]) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save({"format": FORMAT, "version": VERSION, **payload}, tmp)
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
    if ck["version"] != VERSION:
        raise ValueError(f"checkpoint {path} has version {ck['version']}, this tfp-bench reads {VERSION}")
    if agent is not None and ck["agent"] != agent:
        raise ValueError(f"checkpoint {path} holds agent {ck['agent']!r}, not {agent!r}")
    if env_id is not None and ck["env_id"] != env_id:
        raise ValueError(f"checkpoint {path} was trained on {ck['env_id']}, cannot run on {env_id}")
    if track is not None and ck["track"] != track:
        raise ValueError(f"checkpoint {path} was trained on the {ck['track']!r} track, cannot run on {track!r}")
    return ck
