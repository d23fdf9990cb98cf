"""The versioned ``results.json`` schema: building a results file from episode records.

Schema ``tfp-bench/results`` version 1 (top-level keys):
  ``schema``, ``schema_version``; ``env`` {id, version, max_episode_steps}; ``track``
  (obs mode); ``agent`` {name, config, config_hash, checkpoint_sha256, privileged, and for a learned
  agent ``weights_sha256``, the hash of its weights alone};
  ``executor`` {schedule, params, control_dt}; ``seeds`` (the episode seeds, in order);
  ``episodes`` [{seed, success, steps, queries, dt_mean, dt_std, dt_cv, failure_tag}
  and, where the env reports one, ``stage``: the task's privileged progress at the end
  (ObjectSwap: moves done; CountingPickPlace: blocks in the bin; ShellGameTouch: phase)];
  ``summary`` {episodes, successes, success_rate, wilson95: [low, high]};
  ``code`` {package_version, git_commit, git_dirty}; ``packages`` {name: version};
  ``machine`` {platform, python, cpu_count}; ``created`` (UTC ISO time, the only field
  that differs between two runs with the same seeds on one machine).
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import importlib.metadata as md
import os
import platform
import subprocess
from pathlib import Path
from typing import Any

from tfp_bench.core.failures import FAILURE_TAGS  # noqa: F401  (part of the schema)
from tfp_bench.core.io import canonical_json
from tfp_bench.core.stats import wilson_interval
from tfp_bench.envs.registry import RECORDED_PACKAGES as _RECORDED_PACKAGES

SCHEMA = "tfp-bench/results"
SCHEMA_VERSION = 1
#: the core distributions then each simulator row's (``envs/registry.py``), in the order
#: results files have always listed them
RECORDED_PACKAGES: tuple[str, ...] = _RECORDED_PACKAGES
EPISODE_FIELDS: tuple[str, ...] = ("seed", "success", "steps", "queries", "dt_mean", "dt_std", "dt_cv", "failure_tag")
#: recorded when the env's info has them (results files written before ``stage`` lack it);
#: ``task_id`` and ``init_state`` on the LIBERO suites, where one file holds every task
OPTIONAL_EPISODE_FIELDS: tuple[str, ...] = ("stage", "task_id", "init_state", "perturbation")


def config_hash(config: dict[str, Any]) -> str:
    return hashlib.sha256(canonical_json(config).encode()).hexdigest()


def file_sha256(path: str | os.PathLike | None) -> str | None:
    if path is None:
        return None
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def code_version(root: Path | None = None) -> dict[str, Any]:
    """The package version, the git commit of ``root`` (default: this repository) and
    whether its tracked files differ from it, results data and the README excepted."""
    root = Path(__file__).resolve().parent.parent if root is None else Path(root)
    commit, dirty = None, None
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True,
                                check=True, timeout=10).stdout.strip()
        # the whole repository (envs/ and agents/ are code outside this folder); result data
        # under leaderboards/ and the README's results table (rendered with the board) are
        # not code: rendering tables must not mark a run dirty
        status = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--", ":(top)",
                                 ":(top,exclude)leaderboards", ":(top,exclude)README.md"], cwd=root,
                                capture_output=True, text=True, check=True, timeout=10).stdout
        dirty = bool(status.strip())
    except (OSError, subprocess.SubprocessError):
        pass
    return {"package_version": _version("tfp-bench"), "git_commit": commit, "git_dirty": dirty}


def _version(pkg: str) -> str | None:
    try:
        return md.version(pkg)
    except md.PackageNotFoundError:
        return None


def summarize(episodes: list[dict[str, Any]]) -> dict[str, Any]:
    n = len(episodes)
    wins = sum(bool(e["success"]) for e in episodes)
    ci = wilson_interval(wins, n)
    return {"episodes": n, "successes": wins, "success_rate": wins / n, "wilson95": [ci.low, ci.high]}


def build_results(*, env_id: str, max_episode_steps: int, track: str, agent_name: str,
                  agent_config: dict[str, Any], checkpoint: str | None, privileged: bool,
                  executor_params: dict[str, Any], control_dt: float, seeds: list[int],
                  episodes: list[dict[str, Any]], code: dict[str, Any] | None = None,
                  perturbation: str | None = None, weights_sha256: str | None = None) -> dict[str, Any]:
    """A results document; ``episodes`` must be one record per seed, in seed order.
    ``code`` is the code version the episodes ran with (default: read now);
    ``perturbation`` the ``"dim:level"`` every episode ran under (recorded when set);
    ``weights_sha256`` the hash of the checkpoint's weights alone (recorded when set,
    ``Agent.weights_sha256``)."""
    by_seed = {e["seed"]: e for e in episodes}
    if sorted(by_seed) != sorted(seeds) or len(episodes) != len(seeds):
        raise ValueError(f"episode records do not match the seeds: {len(episodes)} records for {len(seeds)} seeds")
    fields = EPISODE_FIELDS + OPTIONAL_EPISODE_FIELDS
    ordered = [{k: by_seed[s][k] for k in fields if k in by_seed[s]} for s in seeds]
    doc = {
        "schema": SCHEMA,
        "schema_version": SCHEMA_VERSION,
        "env": {"id": env_id, "version": env_id.rsplit("-", 1)[-1], "max_episode_steps": max_episode_steps},
        "track": track,
        "agent": {"name": agent_name, "config": agent_config, "config_hash": config_hash(agent_config),
                  "checkpoint_sha256": file_sha256(checkpoint), "privileged": privileged},
        "executor": {"schedule": executor_params["schedule"], "params": executor_params, "control_dt": control_dt},
        "seeds": list(seeds),
        "episodes": ordered,
        "summary": summarize(ordered),
        "code": code if code is not None else code_version(),
        "packages": {p: _version(p) for p in RECORDED_PACKAGES},
        "machine": {"platform": platform.platform(), "python": platform.python_version(),
                    "cpu_count": os.cpu_count()},
        "created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
    }
    if weights_sha256 is not None:
        doc["agent"]["weights_sha256"] = weights_sha256
    if perturbation is not None:
        doc["perturbation"] = perturbation
    return doc
