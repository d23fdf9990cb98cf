"""Validation of results files for the leaderboard: every problem, with its field path."""

from __future__ import annotations

import math
import re
from typing import Any

from tfp_bench.envs import ENV_IDS, TASKS, TRACKS
from tfp_bench.executor import SCHEDULES
from tfp_bench.protocol import test_seeds
from tfp_bench.results import (EPISODE_FIELDS, FAILURE_TAGS, OPTIONAL_EPISODE_FIELDS, SCHEMA, SCHEMA_VERSION,
                               config_hash)
from tfp_bench.stats import wilson_interval

#: the fewest test episodes a leaderboard entry must have
PROTOCOL_EPISODES = 100
_HEX64 = re.compile(r"^[0-9a-f]{64}$")


def _get(doc: Any, path: str, problems: list[str], kind: type | tuple[type, ...]) -> Any:
    cur = doc
    for part in path.split("."):
        if not isinstance(cur, dict) or part not in cur:
            problems.append(f"{path}: missing")
            return None
        cur = cur[part]
    if not isinstance(cur, kind) or (kind in (int, (int, float)) and isinstance(cur, bool)):
        names = kind.__name__ if isinstance(kind, type) else " or ".join(k.__name__ for k in kind)
        problems.append(f"{path}: expected {names}, got {type(cur).__name__}")
        return None
    return cur


def validate_results(doc: Any, min_episodes: int = PROTOCOL_EPISODES) -> list[str]:
    """Problems of a results document (empty when it is acceptable)."""
    p: list[str] = []
    if not isinstance(doc, dict):
        return [f"(root): expected a JSON object, got {type(doc).__name__}"]
    if doc.get("schema") != SCHEMA:
        p.append(f"schema: expected {SCHEMA!r}, got {doc.get('schema')!r}")
    if doc.get("schema_version") != SCHEMA_VERSION:
        p.append(f"schema_version: expected {SCHEMA_VERSION}, got {doc.get('schema_version')!r}")
    env_id = _get(doc, "env.id", p, str)
    if env_id is not None and env_id not in ENV_IDS:
        p.append(f"env.id: unknown env {env_id!r}; valid: {', '.join(ENV_IDS)}")
    version = _get(doc, "env.version", p, str)
    if env_id and version and not env_id.endswith("-" + version):
        p.append(f"env.version: {version!r} does not match env.id {env_id!r}")
    track = _get(doc, "track", p, str)
    modes = TASKS[env_id].obs_modes if env_id in TASKS else TRACKS
    if track is not None and track not in modes:
        p.append(f"track: expected one of {', '.join(modes)}" + (f" for {env_id}" if env_id in TASKS else "")
                 + f", got {track!r}")
    name = _get(doc, "agent.name", p, str)
    if name is not None and not name.strip():
        p.append("agent.name: empty")
    cfg = _get(doc, "agent.config", p, dict)
    h = _get(doc, "agent.config_hash", p, str)
    if cfg is not None and h is not None and h != config_hash(cfg):
        p.append("agent.config_hash: does not match agent.config")
    ck = doc.get("agent", {}).get("checkpoint_sha256") if isinstance(doc.get("agent"), dict) else None
    if ck is not None and (not isinstance(ck, str) or not _HEX64.match(ck)):
        p.append(f"agent.checkpoint_sha256: expected 64 hex digits or null, got {ck!r}")
    sched = _get(doc, "executor.schedule", p, str)
    if sched is not None and sched not in SCHEDULES:
        p.append(f"executor.schedule: expected one of {', '.join(SCHEDULES)}, got {sched!r}")
    params = _get(doc, "executor.params", p, dict)
    if params is not None and sched is not None and params.get("schedule") != sched:
        p.append("executor.params.schedule: differs from executor.schedule")

    seeds = _get(doc, "seeds", p, list)
    episodes = _get(doc, "episodes", p, list)
    if seeds is not None:
        if len(seeds) < min_episodes:
            p.append(f"seeds: {len(seeds)} episodes, the protocol needs at least {min_episodes}")
        if seeds and seeds != test_seeds(len(seeds)):
            p.append(f"seeds: must be the protocol's first {len(seeds)} test seeds "
                     f"({test_seeds(1)[0]}, {test_seeds(1)[0] + 1}, ...)")
    wins = 0
    if episodes is not None:
        if seeds is not None and len(episodes) != len(seeds):
            p.append(f"episodes: {len(episodes)} records for {len(seeds)} seeds")
        for i, ep in enumerate(episodes):
            where = f"episodes[{i}]"
            if not isinstance(ep, dict):
                p.append(f"{where}: expected an object")
                continue
            missing = [k for k in EPISODE_FIELDS if k not in ep]
            if missing:
                p.append(f"{where}: missing {', '.join(missing)}")
                continue
            if not isinstance(ep["success"], bool):
                p.append(f"{where}.success: expected bool, got {type(ep['success']).__name__}")
            wins += bool(ep["success"])
            if seeds is not None and i < len(seeds) and ep["seed"] != seeds[i]:
                p.append(f"{where}.seed: {ep['seed']} differs from seeds[{i}] = {seeds[i]}")
            tag = ep["failure_tag"]
            if ep["success"] and tag is not None:
                p.append(f"{where}.failure_tag: a successful episode has tag {tag!r}")
            if not ep["success"] and tag not in FAILURE_TAGS:
                p.append(f"{where}.failure_tag: expected one of {', '.join(FAILURE_TAGS)}, got {tag!r}")
            for k in ("steps", "queries", *(f for f in OPTIONAL_EPISODE_FIELDS if f in ep)):
                if not isinstance(ep[k], int) or isinstance(ep[k], bool) or ep[k] < 0:
                    p.append(f"{where}.{k}: expected a non-negative integer, got {ep[k]!r}")
    n = _get(doc, "summary.episodes", p, int)
    s = _get(doc, "summary.successes", p, int)
    rate = _get(doc, "summary.success_rate", p, (int, float))
    ci = _get(doc, "summary.wilson95", p, list)
    if episodes is not None and n is not None and n != len(episodes):
        p.append(f"summary.episodes: {n}, but there are {len(episodes)} episode records")
    if episodes is not None and s is not None and s != wins:
        p.append(f"summary.successes: {s}, but {wins} episode records succeed")
    if n and s is not None and rate is not None and not math.isclose(rate, s / n, abs_tol=1e-9):
        p.append(f"summary.success_rate: {rate} != successes / episodes = {s / n}")
    if n and s is not None and 0 <= s <= n and ci is not None:
        w = wilson_interval(s, n)
        if len(ci) != 2 or not all(isinstance(v, (int, float)) for v in ci) or \
                not (math.isclose(ci[0], w.low, abs_tol=1e-6) and math.isclose(ci[1], w.high, abs_tol=1e-6)):
            p.append(f"summary.wilson95: {ci} != Wilson interval of {s}/{n} = [{w.low:.6f}, {w.high:.6f}]")
    for key in ("code", "packages", "machine"):
        _get(doc, key, p, dict)
    _get(doc, "created", p, str)
    return p
