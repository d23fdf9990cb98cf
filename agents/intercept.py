"""Non-privileged scripted references for ``TFP/OccludedIntercept-v0``: they read only the
observation and the ``dt`` the executor reports, and show what the task asks of a memory
without any learning.

- ``intercept-ref``: fits the puck's track y(t) = y0 + v t by least squares to the
  positions seen at the query times it has measured (the running sum of ``dt``), predicts
  when its centre passes under the mark, and times the tap on the same clock.
- ``intercept-ref-nodt``: the same, with every interval taken as the nominal full chunk
  (``horizon * control_dt``): its speed estimate and its clock count queries. When the
  intervals are constant it only works in rescaled time (both are off by the same
  factor) and still taps on time; when they differ between the visible and the hidden
  phase, it taps early or late.
- ``intercept-memoryless``: keeps nothing between queries. While the puck is hidden,
  every query taps with probability ``tap_probability`` (seeded per episode), else it
  waits above the mark: with no memory of the puck, when to tap is chance.

All three close the gripper, move above the mark and wait there; a tap is a fast
descent onto the mark planned inside the chunk, at the control step that makes the
first contact fall at the predicted time.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from tfp_bench.agents.base import Agent, AgentContext
from tfp_bench.core.seeds import RANDOM_AGENT_STREAM, EpisodeRng
from tfp_bench.envs.a1.ee_control import EEControlConfig
from tfp_bench.envs.occluded_intercept_expert import TAP_DEPTH, TAP_HOVER, TAP_LEAD_STEPS

ENV_ID = "TFP/OccludedIntercept-v0"
#: a TCP seen less than this above the mark's top has tapped it (m)
TAPPED_BELOW = 0.02
#: fraction of the remaining distance to the hover point moved per control step (a
#: smooth approach that does not overshoot onto the cover); a tap moves at full speed
APPROACH_GAIN = 0.25
#: metres per unit of an ``ee_delta`` position action
POS_STEP = EEControlConfig().pos_step


def _check_context(ctx: AgentContext, name: str) -> None:
    if ctx.env_id != ENV_ID:
        raise ValueError(f"agent {name!r} is a reference for {ENV_ID} only, got env {ctx.env_id!r}")
    if ctx.obs_mode not in ("state", "state+rgb"):
        raise ValueError(f"agent {name!r} reads the state observation; got track {ctx.obs_mode!r}, "
                         "expected state or state+rgb")
    if ctx.action_dim != 5:
        raise ValueError(f"agent {name!r} acts in control_mode='ee_delta' (5 action dims), "
                         f"got {ctx.action_dim} dims")


def reach_chunk(target: np.ndarray, waypoints: list[np.ndarray], gains: list[float]) -> np.ndarray:
    """(len(waypoints), 5) ``ee_delta`` actions stepping the TCP target from ``target`` (3,)
    towards each waypoint (3,) in turn, one control step each, by ``gains[j]`` of the
    remaining distance and at most ``POS_STEP`` per axis, with yaw 0 and the gripper
    closed."""
    out = np.zeros((len(waypoints), 5))
    pos = np.asarray(target, dtype=np.float64).copy()
    for j, (w, g) in enumerate(zip(waypoints, gains)):
        a = np.clip(g * (np.asarray(w) - pos) / POS_STEP, -1.0, 1.0)
        pos = pos + POS_STEP * a
        out[j, :3] = a
        out[j, 4] = 1.0
    return out


class _InterceptReference(Agent):
    """Shared motion of the references: wait above the mark, tap at step ``j`` of a chunk."""

    def __init__(self, ctx: AgentContext) -> None:
        _check_context(ctx, self.name)
        super().__init__(ctx)
        self._tapped = False

    def _note_contact(self, obs: Mapping[str, Any]) -> None:
        """Remember a tap once the TCP is seen at the mark (then it stays up)."""
        mark_z = float(np.asarray(obs["fixtures"])[1, 2])
        if float(np.asarray(obs["tcp_pose"])[2]) < mark_z + TAPPED_BELOW:
            self._tapped = True

    def _chunk(self, obs: Mapping[str, Any], tap_step: int | None) -> np.ndarray:
        """Hold above the mark, descending from control step ``tap_step`` (None: no tap)."""
        h = self.ctx.horizon
        mark = np.asarray(obs["fixtures"], dtype=np.float64)[1, :3]
        hover, down = mark + [0.0, 0.0, TAP_HOVER], mark + [0.0, 0.0, -TAP_DEPTH]
        goals, gains = [hover] * h, [APPROACH_GAIN] * h
        if tap_step is not None and tap_step < h and not self._tapped:
            start = max(0, tap_step)
            goals = [hover] * start + [down] * (h - start)
            gains = [APPROACH_GAIN] * start + [1.0] * (h - start)
        chunk = reach_chunk(np.asarray(obs["tcp_command"], dtype=np.float64)[:3], goals, gains)
        return chunk.astype(np.float32)


class InterceptReference(_InterceptReference):
    """Estimates the speed from positions at measured times and times the tap on the
    measured clock (see the module doc)."""

    name = "intercept-ref"
    uses_measured_dt = True

    def reset(self, rng: EpisodeRng) -> None:
        self._t = 0.0
        self._first = True
        self._track: list[tuple[float, float]] = []
        self._tapped = False

    def _interval(self, dt: float) -> float:
        return float(dt) if self.uses_measured_dt else self.ctx.horizon * self.ctx.control_dt

    def predicted_pass_time(self, mark_y: float) -> float | None:
        """Seconds (on this agent's clock) when the puck's centre is under ``mark_y``, or
        None before two positions are seen."""
        if len(self._track) < 2:
            return None
        t, y = np.array(self._track).T
        v, y0 = np.polyfit(t, y, 1)
        if v <= 0:
            return None
        return float((mark_y - y0) / v)

    def act(self, obs: Mapping[str, Any], dt: float, instruction: str) -> np.ndarray:
        if not self._first:
            self._t += self._interval(dt)
        self._first = False
        self._note_contact(obs)
        puck = np.asarray(obs["objects"], dtype=np.float64)[0]
        if puck[7] > 0.5:
            self._track.append((self._t, float(puck[1])))
        due = self.predicted_pass_time(float(np.asarray(obs["fixtures"])[1, 1]))
        tap_step = None
        if due is not None and not self._tapped and puck[7] < 0.5:
            step = self.ctx.control_dt if self.uses_measured_dt else self._interval(dt) / self.ctx.horizon
            tap_step = int(round((due - self._t) / step)) - TAP_LEAD_STEPS
        return self._chunk(obs, tap_step)

    def memory_state(self) -> np.ndarray | None:
        return np.array([self._t, float(len(self._track)), float(self._tapped)])

    def config(self) -> dict[str, Any]:
        return {"uses_measured_dt": self.uses_measured_dt}


class InterceptReferenceNoDt(InterceptReference):
    """``intercept-ref`` with every interval taken as the nominal full chunk."""

    name = "intercept-ref-nodt"
    uses_measured_dt = False


class InterceptMemoryless(_InterceptReference):
    """No memory between queries: while the puck is hidden each query taps with
    probability ``tap_probability`` (option, default 0.25), seeded per episode."""

    name = "intercept-memoryless"

    def __init__(self, ctx: AgentContext) -> None:
        super().__init__(ctx)
        p = ctx.options.get("tap_probability", 0.25)
        if isinstance(p, bool) or not isinstance(p, (int, float)) or not 0.0 <= float(p) <= 1.0:
            raise ValueError(f"option tap_probability must be a number in [0, 1], got {p!r}")
        self.tap_probability = float(p)
        self._rng = np.random.default_rng(0)

    def reset(self, rng: EpisodeRng) -> None:
        self._rng = rng.generator(RANDOM_AGENT_STREAM)
        self._tapped = False

    def act(self, obs: Mapping[str, Any], dt: float, instruction: str) -> np.ndarray:
        hidden = float(np.asarray(obs["objects"])[0, 7]) < 0.5
        tap = hidden and self._rng.random() < self.tap_probability
        return self._chunk(obs, 0 if tap else None)  # nothing is carried to the next query

    def config(self) -> dict[str, Any]:
        return {"tap_probability": self.tap_probability}
