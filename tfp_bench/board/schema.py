"""Validation of results files for the leaderboard: every problem, with its field path.

``validate_results`` never raises on the document it is given: whatever the JSON holds, it
returns the list of problems (empty when the file is acceptable). A document it accepts has
the JSON type and a bounded value in every field that the leaderboard's file naming, its
renderers and ``tfp-bench compare`` read, so an accepted file always renders.

Limits: a results file has at most ``MAX_FILE_BYTES`` bytes (checked before parsing, by
``tfp_bench.board.leaderboard``) and ``MAX_EPISODES`` episodes; the JSON nests at most
``MAX_DEPTH`` levels; integers lie within +-``MAX_INT`` (the integers a JSON number holds
exactly everywhere); numbers are finite. Agent names are 1 to 100 characters from letters,
digits and ``_ . : + -`` (the names of built-in agents, entry points and ``module:Class``),
so that a name cannot carry markup or pass for another row's label.

Whether an agent is privileged comes from the agent's class where the name resolves
(``privileged_of``), not from the file.
"""

from __future__ import annotations

import datetime as _dt
import functools
import json
import math
import re
import sys
from collections.abc import Callable
from typing import Any

from tfp_bench.agents.base import Agent
from tfp_bench.agents.registry import available_agents, resolve_agent
from tfp_bench.core.seeds import MAX_TEST_EPISODES, test_seeds
from tfp_bench.core.stats import wilson_interval
from tfp_bench.envs import ENV_IDS, TASKS, TRACKS
from tfp_bench.envs.perturbation import DIMENSIONS, LEVELS, parse_perturbation
from tfp_bench.harness.executor import SCHEDULES
from tfp_bench.harness.results import (EPISODE_FIELDS, FAILURE_TAGS, OPTIONAL_EPISODE_FIELDS, SCHEMA, SCHEMA_VERSION,
                                       config_hash)

#: the fewest test episodes a leaderboard entry must have
PROTOCOL_EPISODES = 100
#: the fewest episodes a perturbed entry needs (one condition of a sweep; LIBERO renders
#: 2-3 steps/s on CPU, so a sweep on these cores runs at least 20 per condition)
PERTURBED_MIN_EPISODES = 20
#: the most bytes a results file may have
MAX_FILE_BYTES = 5_000_000
#: the most episodes (and seeds) a results file may have
MAX_EPISODES = MAX_TEST_EPISODES
#: the deepest nesting of objects and arrays
MAX_DEPTH = 32
#: the largest magnitude of an integer (2**53 - 1)
MAX_INT = 2 ** 53 - 1
#: episode problems listed one by one before the rest are counted
MAX_LISTED_EPISODE_PROBLEMS = 20

_HEX64 = re.compile(r"[0-9a-f]{64}")
_COMMIT = re.compile(r"[0-9a-f]{40}|[0-9a-f]{64}")
AGENT_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.:+-]{0,99}")
_TRAIN_MODE = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.+-]{0,31}")
_MISSING = object()


# ------------------------------------------------------------------ values and messages
def json_type(value: Any) -> str:
    """The JSON name of a value's type (``integer``, ``string``, ...)."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "boolean"
    if isinstance(value, int):
        return "integer"
    if isinstance(value, float):
        return "number"
    if isinstance(value, str):
        return "string"
    if isinstance(value, list):
        return "array"
    if isinstance(value, dict):
        return "object"
    return type(value).__name__


def show(value: Any, limit: int = 60) -> str:
    """A short form of a value for a problem message: strings and numbers as their repr,
    booleans and null as in JSON, small containers as JSON, all cut at ``limit``
    characters; huge integers and large containers by their size."""
    if isinstance(value, bool) or value is None:
        return {True: "true", False: "false", None: "null"}[value]
    if isinstance(value, int) and not is_int(value):
        return f"an integer of about {int(value.bit_length() * 0.30103) + 1} digits"
    if isinstance(value, (dict, list)):
        return _show_container(value, limit)
    if isinstance(value, str) and len(value) > limit:
        return repr(value[:limit]) + f"... ({len(value)} characters)"
    if isinstance(value, (str, int, float)):
        return repr(value)
    return f"a {type(value).__name__}"


def _show_container(value: dict | list, limit: int) -> str:
    """A small array or object as (shortened) JSON; a large one by its size."""
    if len(value) <= 8:
        try:
            text = json.dumps(value, ensure_ascii=False, default=repr)
        except (ValueError, RecursionError):
            text = ""
        if text:
            return text if len(text) <= limit else text[:limit] + f"... ({len(text)} characters)"
    return f"an {json_type(value)} of {len(value)} items"


def is_int(v: Any) -> bool:
    """An integer (not a boolean) within +-MAX_INT."""
    return isinstance(v, int) and not isinstance(v, bool) and -MAX_INT <= v <= MAX_INT


def is_count(v: Any) -> bool:
    """A non-negative integer within MAX_INT."""
    return is_int(v) and v >= 0


def is_number(v: Any) -> bool:
    """A finite number (integer within +-MAX_INT or float), not a boolean."""
    return is_int(v) or (isinstance(v, float) and math.isfinite(v))


def is_nonneg_number(v: Any) -> bool:
    """A finite number >= 0."""
    return is_number(v) and v >= 0


def is_positive_number(v: Any) -> bool:
    """A finite number > 0."""
    return is_number(v) and v > 0


def is_str(v: Any) -> bool:
    """A string."""
    return isinstance(v, str)


def is_bool(v: Any) -> bool:
    """A real boolean (``true``/``false``, not 0/1)."""
    return isinstance(v, bool)


def is_object(v: Any) -> bool:
    """A JSON object."""
    return isinstance(v, dict)


def is_array(v: Any) -> bool:
    """A JSON array."""
    return isinstance(v, list)


def matches(pattern: re.Pattern[str]) -> Callable[[Any], bool]:
    """A check that a value is a string matching ``pattern`` in full."""
    return lambda v: isinstance(v, str) and pattern.fullmatch(v) is not None


def or_null(check: Callable[[Any], bool]) -> Callable[[Any], bool]:
    """A check that also accepts null."""
    return lambda v: v is None or check(v)


def is_iso_time(v: Any) -> bool:
    """An ISO 8601 date or date-time string of at most 64 characters."""
    if not isinstance(v, str) or len(v) > 64:
        return False
    try:
        _dt.datetime.fromisoformat(v)
    except ValueError:
        return False
    return True


# ------------------------------------------------------------------ JSON shape
def _child_path(path: str, key: Any) -> str:
    """The field path of a child: ``a.b`` for a key, ``a[3]`` for an index (odd keys quoted)."""
    if isinstance(key, int):
        return f"{path}[{key}]"
    text = key if re.fullmatch(r"[A-Za-z0-9_+-]{1,40}", key) else repr(key[:40])
    return f"{path}.{text}" if path else text


def json_problems(doc: Any, limit: int = 20) -> list[str]:
    """Problems of the JSON as a whole: nesting deeper than MAX_DEPTH, integers beyond
    +-MAX_INT, non-finite numbers (NaN, Infinity), non-string keys and non-JSON values.
    Walks the document without recursion, so any depth is safe."""
    problems: list[str] = []
    stack: list[tuple[str, Any, int]] = [("", doc, 0)]
    while stack and len(problems) < limit:
        path, value, depth = stack.pop()
        where = path or "(root)"
        if isinstance(value, (dict, list)):
            if depth >= MAX_DEPTH:
                short = where if len(where) <= 80 else where[:40] + "..." + where[-20:]
                problems.append(f"{short}: expected at most {MAX_DEPTH} levels of nesting, got more")
                continue
            items = value.items() if isinstance(value, dict) else enumerate(value)
            for key, child in items:
                if isinstance(value, dict) and not isinstance(key, str):
                    problems.append(f"{where}: expected string keys, got {show(key)}")
                    continue
                stack.append((_child_path(path, key), child, depth + 1))
        elif isinstance(value, bool) or value is None or isinstance(value, str):
            continue
        elif isinstance(value, int):
            if not is_int(value):
                problems.append(f"{where}: expected an integer within +-{MAX_INT}, got {show(value)}")
        elif isinstance(value, float):
            if not math.isfinite(value):
                problems.append(f"{where}: expected a finite number, got {value!r}")
        else:
            problems.append(f"{where}: expected a JSON value, got {type(value).__name__}")
    if stack and len(problems) >= limit:
        problems.append(f"(and possibly more problems of the same kind; the first {limit} are listed)")
    return problems


# ------------------------------------------------------------------ field access
def lookup(doc: Any, path: str) -> Any:
    """The value at a dotted path, or ``_MISSING``."""
    cur = doc
    for part in path.split("."):
        if not isinstance(cur, dict) or part not in cur:
            return _MISSING
        cur = cur[part]
    return cur


def need(doc: Any, path: str, p: list[str], check: Callable[[Any], bool], expected: str,
         optional: bool = False) -> Any:
    """The value at ``path`` when it passes ``check``; else None, with the problem added to ``p``
    ("missing", unless ``optional``, or "expected <expected>, got <what came>")."""
    value = lookup(doc, path)
    if value is _MISSING:
        if not optional:
            p.append(f"{path}: missing")
        return None
    if not check(value):
        p.append(f"{path}: expected {expected}, got {show(value)}")
        return None
    return value


# ------------------------------------------------------------------ privilege
def agent_privilege(name: Any) -> bool | None:
    """The ``privileged`` attribute of the agent class that ``name`` resolves to (a built-in
    name, an installed entry point, or a ``module:Class`` whose module is this package's
    or already imported: a file never makes us import a module), or None when it does not
    resolve to an agent class here."""
    if not isinstance(name, str) or AGENT_NAME.fullmatch(name) is None:
        return None
    return _resolved_privilege(name)


@functools.lru_cache(maxsize=512)
def _resolved_privilege(name: str) -> bool | None:
    """``agent_privilege`` of a well-formed name, cached (resolving may import a module)."""
    module = name.partition(":")[0]
    if ":" in name and name not in available_agents() and module not in sys.modules \
            and not module.startswith("tfp_bench."):
        return None  # reading a file must not import (run) a module the file names
    try:
        cls = resolve_agent(name)
    except Exception:  # an unknown name, or a module that fails to import: not resolvable
        return None
    if not (isinstance(cls, type) and issubclass(cls, Agent)):
        return None
    flag = getattr(cls, "privileged", None)
    return flag if isinstance(flag, bool) else None


def privileged_of(doc: Any) -> bool:
    """Whether a results document's agent is privileged: from the agent's class where its
    name resolves here, else the file's ``agent.privileged`` (true only if it is ``true``)."""
    resolved = agent_privilege(lookup(doc, "agent.name"))
    return resolved if resolved is not None else lookup(doc, "agent.privileged") is True


def _check_privilege(name: str | None, flag: bool | None, p: list[str]) -> None:
    """A problem when the file's flag differs from the resolvable agent's."""
    if name is None or flag is None:
        return
    resolved = agent_privilege(name)
    if resolved is not None and resolved != flag:
        p.append(f"agent.privileged: the agent {name!r} is {'' if resolved else 'not '}privileged, "
                 f"the file says {'true' if flag else 'false'}")


# ------------------------------------------------------------------ sections
def _check_header(doc: dict[str, Any], p: list[str]) -> None:
    """schema, env, track."""
    if doc.get("schema") != SCHEMA:
        p.append(f"schema: expected {SCHEMA!r}, got {show(doc.get('schema'))}")
    if not is_int(doc.get("schema_version")) or doc.get("schema_version") != SCHEMA_VERSION:
        p.append(f"schema_version: expected {SCHEMA_VERSION}, got {show(doc.get('schema_version'))}")
    env_id = need(doc, "env.id", p, is_str, "a string")
    if env_id is not None and env_id not in ENV_IDS:
        p.append(f"env.id: unknown env {show(env_id)}; expected one of {', '.join(ENV_IDS)}")
    version = need(doc, "env.version", p, is_str, "a string")
    if env_id and version and not env_id.endswith("-" + version):
        p.append(f"env.version: expected the suffix of env.id {env_id!r}, got {show(version)}")
    need(doc, "env.max_episode_steps", p, lambda v: is_count(v) and v > 0, "a positive integer")
    track = need(doc, "track", p, is_str, "a string")
    modes = TASKS[env_id].obs_modes if env_id in TASKS else TRACKS
    if track is not None and track not in modes:
        p.append(f"track: expected one of {', '.join(modes)}" + (f" for {env_id}" if env_id in TASKS else "")
                 + f", got {track!r}")


def _check_agent(doc: dict[str, Any], p: list[str]) -> None:
    """agent: name, config and its hash, training fields, checkpoint hash, privilege."""
    name = need(doc, "agent.name", p, matches(AGENT_NAME),
                "1-100 characters from letters, digits and _ . : + - (starting with a letter or digit)")
    cfg = need(doc, "agent.config", p, is_object, "an object")
    h = need(doc, "agent.config_hash", p, matches(_HEX64), "64 hex digits")
    if cfg is not None and h is not None and h != config_hash(cfg):
        p.append(f"agent.config_hash: does not match agent.config (expected its sha256 {config_hash(cfg)}, got {h})")
    if cfg is not None and "train" in cfg:
        if need(doc, "agent.config.train", p, is_object, "an object") is not None:
            need(doc, "agent.config.train.steps", p, is_count, "a non-negative integer", optional=True)
            need(doc, "agent.config.train.mode", p, matches(_TRAIN_MODE),
                 "1-32 characters from letters, digits and _ . + -", optional=True)
    need(doc, "agent.config.dataset_sha256", p, or_null(matches(_HEX64)), "64 hex digits or null", optional=True)
    need(doc, "agent.checkpoint_sha256", p, or_null(matches(_HEX64)), "64 hex digits or null", optional=True)
    need(doc, "agent.weights_sha256", p, matches(_HEX64), "64 hex digits", optional=True)
    flag = need(doc, "agent.privileged", p, is_bool, "true or false")
    _check_privilege(name, flag, p)


def _check_executor(doc: dict[str, Any], p: list[str]) -> None:
    """executor: schedule, params, control_dt."""
    sched = need(doc, "executor.schedule", p, is_str, "a string")
    if sched is not None and sched not in SCHEDULES:
        p.append(f"executor.schedule: expected one of {', '.join(SCHEDULES)}, got {sched!r}")
    params = need(doc, "executor.params", p, is_object, "an object")
    if params is not None and sched is not None and params.get("schedule") != sched:
        got = show(params.get("schedule"))
        p.append(f"executor.params.schedule: expected {sched!r} (executor.schedule), got {got}")
    need(doc, "executor.control_dt", p, is_positive_number, "a positive number")


def _check_seeds(doc: dict[str, Any], p: list[str], min_episodes: int) -> list[int] | None:
    """The seeds when they are the protocol's first test seeds, bounded in number."""
    seeds = need(doc, "seeds", p, is_array, "an array")
    if seeds is None:
        return None
    if len(seeds) > MAX_EPISODES:
        p.append(f"seeds: expected at most {MAX_EPISODES} seeds, got {len(seeds)}")
        return None
    bad = next((i for i, s in enumerate(seeds) if not is_count(s)), None)
    if bad is not None:
        p.append(f"seeds[{bad}]: expected a non-negative integer, got {show(seeds[bad])}")
        return None
    if len(seeds) < min_episodes:
        p.append(f"seeds: {len(seeds)} episodes, the protocol needs at least {min_episodes}")
    if seeds and seeds != test_seeds(len(seeds)):
        p.append(f"seeds: must be the protocol's first {len(seeds)} test seeds "
                 f"({test_seeds(1)[0]}, {test_seeds(1)[0] + 1}, ...)")
    return seeds


def _episode_problems(i: int, ep: Any, seeds: list[int] | None) -> list[str]:
    """Problems of one episode record."""
    where = f"episodes[{i}]"
    if not isinstance(ep, dict):
        return [f"{where}: expected an object, got {show(ep)}"]
    missing = [k for k in EPISODE_FIELDS if k not in ep]
    if missing:
        return [f"{where}: missing {', '.join(missing)}"]
    out = []
    if not is_count(ep["seed"]):
        out.append(f"{where}.seed: expected a non-negative integer, got {show(ep['seed'])}")
    elif seeds is not None and i < len(seeds) and ep["seed"] != seeds[i]:
        out.append(f"{where}.seed: {ep['seed']} differs from seeds[{i}] = {seeds[i]}")
    success, tag = ep["success"], ep["failure_tag"]
    if not isinstance(success, bool):
        out.append(f"{where}.success: expected true or false, got {show(success)}")
    elif success and tag is not None:
        out.append(f"{where}.failure_tag: a successful episode has tag {show(tag)}; expected null")
    elif not success and (not isinstance(tag, str) or tag not in FAILURE_TAGS):
        out.append(f"{where}.failure_tag: expected one of {', '.join(FAILURE_TAGS)}, got {show(tag)}")
    if "perturbation" in ep and not _is_perturbation_record(ep["perturbation"]):
        out.append(f"{where}.perturbation: expected an object with dim, level and magnitude, got "
                   f"{show(ep['perturbation'])}")
    for k in ("steps", "queries", *(f for f in OPTIONAL_EPISODE_FIELDS if f in ep and f != "perturbation")):
        if not is_count(ep[k]):
            out.append(f"{where}.{k}: expected a non-negative integer, got {show(ep[k])}")
    for k in ("dt_mean", "dt_std", "dt_cv"):
        if not is_nonneg_number(ep[k]):
            out.append(f"{where}.{k}: expected a finite non-negative number, got {show(ep[k])}")
    return out


def _is_perturbation_record(v: Any) -> bool:
    """An episode's drawn perturbation: an object with ``dim`` (a known dimension),
    ``level`` (1-5) and a finite non-negative ``magnitude``."""
    return (isinstance(v, dict) and v.get("dim") in DIMENSIONS and is_count(v.get("level")) and v["level"] in LEVELS
            and is_nonneg_number(v.get("magnitude")))


def _check_episodes(doc: dict[str, Any], p: list[str], seeds: list[int] | None) -> tuple[list | None, int]:
    """The episode records (None when unusable) and how many succeed."""
    episodes = need(doc, "episodes", p, is_array, "an array")
    if episodes is None:
        return None, 0
    if len(episodes) > MAX_EPISODES:
        p.append(f"episodes: expected at most {MAX_EPISODES} records, got {len(episodes)}")
        return None, 0
    if seeds is not None and len(episodes) != len(seeds):
        p.append(f"episodes: {len(episodes)} records for {len(seeds)} seeds")
    found: list[str] = []
    for i, ep in enumerate(episodes):
        found += _episode_problems(i, ep, seeds)
    p += found[:MAX_LISTED_EPISODE_PROBLEMS]
    if len(found) > MAX_LISTED_EPISODE_PROBLEMS:
        p.append(f"episodes: {len(found) - MAX_LISTED_EPISODE_PROBLEMS} more episode problems not listed")
    wins = sum(1 for ep in episodes if isinstance(ep, dict) and ep.get("success") is True)
    return episodes, wins


def _check_summary(doc: dict[str, Any], p: list[str], episodes: list | None, wins: int) -> None:
    """summary: counts match the records, rate and Wilson interval match the counts."""
    n = need(doc, "summary.episodes", p, lambda v: is_count(v) and v > 0, "a positive integer")
    s = need(doc, "summary.successes", p, is_count, "a non-negative integer")
    rate = need(doc, "summary.success_rate", p, is_number, "a finite number")
    ci = need(doc, "summary.wilson95", p, lambda v: is_array(v) and len(v) == 2 and all(map(is_number, v)),
              "an array of two finite numbers")
    if episodes is not None and n is not None and n != len(episodes):
        p.append(f"summary.episodes: {n}, but there are {len(episodes)} episode records")
    if episodes is not None and s is not None and s != wins:
        p.append(f"summary.successes: {s}, but {wins} episode records succeed")
    if n is None or s is None:
        return
    if s > n:
        p.append(f"summary.successes: expected at most summary.episodes = {n}, got {s}")
        return
    if rate is not None and not math.isclose(rate, s / n, abs_tol=1e-9):
        p.append(f"summary.success_rate: {rate} != successes / episodes = {s / n}")
    if ci is not None:
        w = wilson_interval(s, n)
        if not (math.isclose(ci[0], w.low, abs_tol=1e-6) and math.isclose(ci[1], w.high, abs_tol=1e-6)):
            p.append(f"summary.wilson95: {ci} != Wilson interval of {s}/{n} = [{w.low:.6f}, {w.high:.6f}]")


def _check_provenance(doc: dict[str, Any], p: list[str]) -> None:
    """code (commit and dirty flag), packages, machine, created."""
    if need(doc, "code", p, is_object, "an object") is not None:
        need(doc, "code.package_version", p, or_null(is_str), "a string or null", optional=True)
        commit = lookup(doc, "code.git_commit")
        need(doc, "code.git_commit", p, or_null(matches(_COMMIT)), "40 or 64 hex digits or null")
        dirty = lookup(doc, "code.git_dirty")
        if dirty is _MISSING:
            p.append("code.git_dirty: missing")
        elif not (isinstance(dirty, bool) or (dirty is None and commit is None)):
            p.append(f"code.git_dirty: expected true or false (null only with a null git_commit), got {show(dirty)}")
    for key in ("packages", "machine"):
        need(doc, key, p, is_object, "an object")
    need(doc, "created", p, is_iso_time, "an ISO 8601 date-time string (e.g. 2026-12-13T04:01:33+00:00)")


def _validate(doc: dict[str, Any], min_episodes: int) -> list[str]:
    """Every field check of a document whose JSON shape is sound."""
    p: list[str] = []
    _check_header(doc, p)
    _check_agent(doc, p)
    _check_executor(doc, p)
    seeds = _check_seeds(doc, p, min_episodes)
    episodes, wins = _check_episodes(doc, p, seeds)
    _check_summary(doc, p, episodes, wins)
    _check_provenance(doc, p)
    _check_perturbation(doc, p, episodes)
    return p


def _check_perturbation(doc: dict[str, Any], p: list[str], episodes: list | None) -> None:
    """``perturbation`` (optional): ``"dim:level"``, and every episode drawn under it."""
    if "perturbation" not in doc:
        if episodes and any(isinstance(e, dict) and "perturbation" in e for e in episodes):
            p.append("episodes: records carry a perturbation but the file has no top-level perturbation")
        return

    try:
        want = parse_perturbation(doc["perturbation"])
    except ValueError as exc:
        p.append(f"perturbation: {exc}")
        return
    if want is None:
        p.append("perturbation: expected 'DIM:LEVEL', got null (leave the key out for a clean run)")
        return
    for i, e in enumerate(episodes or []):
        rec = e.get("perturbation") if isinstance(e, dict) else None
        if not isinstance(rec, dict) or (rec.get("dim"), rec.get("level")) != (want.dim, want.level):
            p.append(f"episodes[{i}].perturbation: expected the parameters of {want.name}, got {show(rec)}")
            break


def validate_results(doc: Any, min_episodes: int = PROTOCOL_EPISODES) -> list[str]:
    """Problems of a results document (empty when it is acceptable); never raises."""
    if not isinstance(doc, dict):
        return [f"(root): expected a JSON object, got {show(doc)}"]
    shape = json_problems(doc)
    if shape:
        return shape
    try:
        return _validate(doc, min_episodes)
    except Exception as exc:  # fail closed: a check that broke is a rejected file, never a traceback
        return [f"(file): could not be checked ({type(exc).__name__}: {str(exc)[:200]}); "
                "expected a results document as written by tfp-bench eval"]
