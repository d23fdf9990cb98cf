"""Scripted expert for TFP/OccludedIntercept-v0 (privileged: the puck's speed and the clock)."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from .a1.expert import A1Expert
from .occluded_intercept import OccludedInterceptEnv

#: TCP height above the mark while waiting, and how far below the roof the tap aims (m)
TAP_HOVER = 0.03
TAP_DEPTH = 0.005
#: control steps from the start of the tap's descent to the first contact (measured with
#: the default arm and servo gains: in ``ee_delta`` mode the target reaches the roof in two
#: steps and the fingers a few steps later; joint targets are followed faster)
TAP_LEAD_STEPS = 5
TAP_LEAD_STEPS_JOINT = 2


def tap_descent(env: OccludedInterceptEnv) -> np.ndarray:
    """(3,) the TCP point a tap descends to: just below the mark's top."""
    return env.mark_pos + np.array([0.0, 0.0, -TAP_DEPTH])


def tap_hover(env: OccludedInterceptEnv) -> np.ndarray:
    """(3,) the TCP point above the mark where a tap waits."""
    return env.mark_pos + np.array([0.0, 0.0, TAP_HOVER])


class OccludedInterceptExpert(A1Expert):
    """Closes the gripper, moves above the mark, waits until the puck is due (from its
    true speed and the true clock), taps, lifts and returns home."""

    def plan(self, env: OccludedInterceptEnv) -> Iterator[list[np.ndarray]]:
        yield self.pause(self.config.max_pause)
        yield self.gripper(1.0)
        yield self.move(tap_hover(env), 0.0)
        # the next segment starts after the actions still queued
        start = env._elapsed + len(self._queue)
        lead = TAP_LEAD_STEPS if env.control_mode == "ee_delta" else TAP_LEAD_STEPS_JOINT
        due = int(round(env.pass_time / env.config.control_dt)) - lead
        yield [self._action()] * max(0, due - start)
        yield self.move(tap_descent(env), 0.0, speed=10.0)
        yield self.move(tap_hover(env), 0.0, speed=0.2)
        yield self.go_home()
