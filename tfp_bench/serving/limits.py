"""What a policy server accepts: every field of every frame checked against
:class:`ServerLimits` before it reaches an agent (a frame comes from whoever can reach the
port, so each one is untrusted).

Example:
    >>> check_dt(0.25, ServerLimits())
    0.25
    >>> check_dt(float("nan"), ServerLimits())
    Traceback (most recent call last):
    ...
    ValueError: 'dt' must be a finite number of seconds in (0, 60], got nan
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from tfp_bench.envs import check_env_id, check_obs_mode


@dataclass(frozen=True)
class ServerLimits:
    """Bounds of a policy server.

    Attributes:
        max_connections: clients served at once; one more is told the server is busy.
        idle_timeout_s: a connection that sends nothing for this long is closed.
        max_frame_bytes: the largest frame accepted (the websocket's own cap).
        max_horizon: the largest chunk length H a context may ask for.
        max_action_dim: the most action dimensions Da.
        max_array_values: the most values in one observation array.
        max_obs_entries: the most entries in one observation.
        max_dt_s: the longest interval between two queries.
        max_control_dt_s: the longest control period.
        max_text: the longest instruction or env id (characters).
    """

    max_connections: int = 8
    idle_timeout_s: float = 300.0
    max_frame_bytes: int = 16 * 2**20
    max_horizon: int = 256
    max_action_dim: int = 64
    max_array_values: int = 1 << 21
    max_obs_entries: int = 32
    max_dt_s: float = 60.0
    max_control_dt_s: float = 10.0
    max_text: int = 1024

    def __post_init__(self) -> None:
        for name in ("max_connections", "max_frame_bytes", "max_horizon", "max_action_dim", "max_array_values",
                     "max_obs_entries", "max_text"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"ServerLimits.{name} must be an integer >= 1, got {v!r}")
        for name in ("idle_timeout_s", "max_dt_s", "max_control_dt_s"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not 0 < v < math.inf:
                raise ValueError(f"ServerLimits.{name} must be a finite number > 0, got {v!r}")


def _number(value: Any, name: str, low: float, high: float, unit: str = "") -> float:
    ok = isinstance(value, int | float | np.integer | np.floating) and not isinstance(value, bool | np.bool_)
    if not ok or not (math.isfinite(float(value)) and low < float(value) <= high):
        raise ValueError(f"{name!r} must be a finite number{unit} in ({low:g}, {high:g}], got {value!r}")
    return float(value)


def check_dt(value: Any, limits: ServerLimits) -> float:
    return _number(value, "dt", 0.0, limits.max_dt_s, " of seconds")


def check_text(value: Any, name: str, limits: ServerLimits) -> str:
    if not isinstance(value, str) or len(value) > limits.max_text:
        raise ValueError(f"{name!r} must be a string of at most {limits.max_text} characters, got "
                         f"{type(value).__name__} {str(value)[:40]!r}")
    return value


def check_context(context: Any, limits: ServerLimits, keys: tuple[str, ...]) -> dict[str, Any]:
    """A client's context with every field checked: a registered env id, a track it has,
    a horizon and action bounds within the limits, a finite control period."""
    if not isinstance(context, dict) or any(k not in context for k in keys):
        raise ValueError(f"the first message must be {{'context': {{{', '.join(keys)}}}}}, got "
                         f"{str(context)[:120]}")
    env_id = check_env_id(check_text(context["env_id"], "env_id", limits))
    obs_mode = check_text(context["obs_mode"], "obs_mode", limits)
    check_obs_mode(env_id, obs_mode)
    horizon = context["horizon"]
    if isinstance(horizon, bool) or not isinstance(horizon, int | np.integer) or not 1 <= horizon <= limits.max_horizon:
        raise ValueError(f"'horizon' must be an integer in [1, {limits.max_horizon}], got {horizon!r}")
    bounds = []
    for name in ("action_low", "action_high"):
        v = context[name]
        if not isinstance(v, list | tuple) or not 1 <= len(v) <= limits.max_action_dim:
            raise ValueError(f"{name!r} must be a list of 1 to {limits.max_action_dim} numbers, got {str(v)[:60]}")
        bounds.append(tuple(_number(x, name, -math.inf, math.inf) for x in v))
    if len(bounds[0]) != len(bounds[1]) or any(lo >= hi for lo, hi in zip(*bounds)):
        raise ValueError(f"'action_low' and 'action_high' must have one length and low < high, got {bounds}")
    control_dt = _number(context["control_dt"], "control_dt", 0.0, limits.max_control_dt_s, " of seconds")
    return {"env_id": env_id, "obs_mode": obs_mode, "horizon": int(horizon), "action_low": bounds[0],
            "action_high": bounds[1], "control_dt": control_dt}


def check_obs(obs: Any, limits: ServerLimits) -> dict[str, np.ndarray]:
    """An observation map: string keys, numeric arrays within the size limit, all finite."""
    if not isinstance(obs, dict) or len(obs) > limits.max_obs_entries:
        raise ValueError(f"'obs' must be a map of at most {limits.max_obs_entries} arrays, got "
                         f"{type(obs).__name__}" + (f" of {len(obs)}" if isinstance(obs, dict) else ""))
    out = {}
    for key, value in obs.items():
        if not isinstance(key, str) or len(key) > 64:
            raise ValueError(f"'obs' keys must be short strings, got {str(key)[:40]!r}")
        if key == "instruction":
            continue
        a = np.asarray(value) if isinstance(value, np.ndarray | list | int | float) else None
        if a is None or a.dtype.kind not in "biuf" or a.size > limits.max_array_values:
            raise ValueError(f"'obs'[{key!r}] must be a numeric array of at most {limits.max_array_values} values, "
                             f"got {type(value).__name__}" + (f" {a.dtype} of {a.size}" if a is not None else ""))
        if a.dtype.kind == "f" and not np.isfinite(a).all():
            raise ValueError(f"'obs'[{key!r}] holds NaN or inf; observations must be finite")
        out[key] = a
    return out
