"""Noise injected into the actions a demonstrating expert executes (DART, Laskey et al.
2017, "DART: Noise Injection for Robust Imitation Learning").

The expert's executed actions are perturbed, so the demonstrations visit the states a
learner that errs a little reaches; what is recorded is still the expert's clean chunk,
planned at the state the episode is actually in (the oracle replans at every query from
the simulator's state). The noise is Gaussian, independent per control step and per arm
dimension, with standard deviation ``sigma`` times that dimension's half-range (for the
delta action spaces in [-1, 1], ``sigma`` itself); the gripper command is left as planned
(noise on a binary command flips a grasp instead of widening the states visited), and
the last ``QUIET_LAST`` steps of an episode with a step limit run as planned, so that the
expert can end at rest where the task judges its final state (the A1 tasks ask the arm to
be home and still). It is drawn from the episode seed's ``DEMO_NOISE_STREAM``, so a seed
gives one episode.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from tfp_bench.core.seeds import DEMO_NOISE_STREAM, stream

#: the largest noise accepted, as a fraction of an arm dimension's half-range
MAX_DEMO_NOISE = 1.0
#: the final control steps of an episode that run without noise (2 s at 20 Hz)
QUIET_LAST = 40


def check_demo_noise(sigma: Any) -> float:
    """``sigma`` as a float in [0, ``MAX_DEMO_NOISE``], or ValueError saying what came."""
    if isinstance(sigma, bool) or not isinstance(sigma, (int, float, np.number)) or not np.isfinite(sigma) \
            or not 0.0 <= float(sigma) <= MAX_DEMO_NOISE:
        raise ValueError(f"demonstration noise must be a number in [0, {MAX_DEMO_NOISE:g}] (a fraction of each arm "
                         f"dimension's half-range), got {sigma!r}")
    return float(sigma)


class DemoNoise(gym.ActionWrapper):
    """Adds seeded Gaussian noise to the first ``arm_dims`` entries of every action.

    Args:
        env: an env with a 1-D Box action space.
        sigma: standard deviation as a fraction of each arm dimension's half-range, in
            [0, ``MAX_DEMO_NOISE``].
        arm_dims: the leading action entries that command the arm (None: all but the last,
            the gripper).

    ``last_noise`` holds the (Da,) noise added to the last action (zeros on the gripper,
    and on every entry in the last ``QUIET_LAST`` steps).
    """

    def __init__(self, env: gym.Env, sigma: float, arm_dims: int | None = None) -> None:
        super().__init__(env)
        space = env.action_space
        if not isinstance(space, spaces.Box) or len(space.shape) != 1:
            raise ValueError(f"DemoNoise needs a 1-D Box action space, got {space}")
        self.sigma = check_demo_noise(sigma)
        n = space.shape[0] - 1 if arm_dims is None else int(arm_dims)
        if not 0 <= n <= space.shape[0]:
            raise ValueError(f"DemoNoise arm_dims must be in [0, {space.shape[0]}], got {arm_dims!r}")
        half = (np.asarray(space.high, np.float64) - np.asarray(space.low, np.float64)) / 2
        self._scale = np.zeros(space.shape[0])
        self._scale[:n] = self.sigma * half[:n]
        self._rng = np.random.default_rng(0)
        self.last_noise = np.zeros(space.shape[0])
        limit = getattr(env.spec, "max_episode_steps", None)
        self._quiet_from = None if limit is None else max(0, int(limit) - QUIET_LAST)
        self._steps = 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        # the episode's own stream when seeded; otherwise the env's generator (which reset seeded)
        self._rng = np.random.default_rng(stream(seed, DEMO_NOISE_STREAM) if seed is not None
                                          else self.env.unwrapped.np_random.integers(2**63))
        self._steps = 0
        return obs, info

    def action(self, action: Any) -> np.ndarray:
        a = np.asarray(action)
        if a.shape != self.action_space.shape or a.dtype.kind not in "fiu":
            return action   # the env's own check says what was expected
        a = a.astype(np.float64)
        self._steps += 1
        quiet = self._quiet_from is not None and self._steps > self._quiet_from
        self.last_noise = np.zeros(a.shape) if quiet else self._rng.normal(size=a.shape) * self._scale
        return np.clip(a + self.last_noise, self.action_space.low, self.action_space.high)
