"""The one env contract (``envs/base.py``): a perturbation dimension is one row of
``perturbation.spec.DIMENSION_SPECS`` plus a ``_perturb_<dim>`` hook per backend; an env
without the hook refuses the dimension, naming itself and the dimensions it takes."""

from __future__ import annotations

import numpy as np
import pytest

import tfp_bench  # noqa: F401  (registers the envs)
from tfp_bench.envs.base import TaskEnv
from tfp_bench.envs.object_swap import ObjectSwapEnv
from tfp_bench.envs.occluded_intercept import OccludedInterceptEnv
from tfp_bench.envs.perturbation import DIMENSIONS, DIMENSION_SPECS, DimensionSpec, Perturbation, dimension_index
from tfp_bench.envs.perturbation.spec import _band


def _draw_gravity(rng, level, n_joints, layout_kinds):
    change = _band(rng, level, 0.05)
    return {"magnitude": change, "unit": "relative gravity change", "scale": 1.0 + change}


@pytest.fixture
def gravity(monkeypatch):
    """A dimension added at run time (the spec row only; it is removed afterwards)."""
    monkeypatch.setitem(DIMENSION_SPECS, "gravity", DimensionSpec("gravity", _draw_gravity))
    return "gravity"


class HeavySwapEnv(ObjectSwapEnv):
    """ObjectSwap with the new dimension's hook: gravity scaled by the drawn factor."""

    def _perturb_gravity(self, p):
        self.model.opt.gravity[:] = self._nominal_gravity * p.params["scale"]
        p.record({"gravity_z": float(self.model.opt.gravity[2])})

    def reset(self, *, seed=None, options=None):
        if not hasattr(self, "_nominal_gravity"):
            self._nominal_gravity = self.model.opt.gravity.copy()
        self.model.opt.gravity[:] = self._nominal_gravity   # every episode starts from the nominal model
        return super().reset(seed=seed, options=options)


def test_a_dimension_added_at_run_time_runs_an_episode_on_an_env_with_its_hook(gravity):
    assert "gravity" in HeavySwapEnv.perturbation_dims() and "gravity" not in ObjectSwapEnv.perturbation_dims()
    assert dimension_index("gravity") == len(DIMENSIONS)   # appended: the built-in indices stay
    env = HeavySwapEnv(perturbation="gravity:3")
    obs, info = env.reset(seed=5)
    p = info["perturbation"]
    assert p["dim"] == "gravity" and p["level"] == 3 and 0.10 < p["magnitude"] <= 0.15
    assert np.isclose(p["gravity_z"], -9.81 * p["scale"])
    again = HeavySwapEnv(perturbation="gravity:3").reset(seed=5)[1]["perturbation"]
    assert again == p   # the same seed draws the same parameters
    env.action_space.seed(0)
    for _ in range(10):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert obs in env.observation_space and not truncated
    _, clean = env.reset(seed=5, options={"perturbation": None})
    assert "perturbation" not in clean and np.isclose(env.model.opt.gravity[2], -9.81)
    numeric = HeavySwapEnv(perturbation="gravity:1", info="numeric").reset(seed=5)[1]["perturbation"]
    assert numeric[0] == dimension_index("gravity") and numeric[1] == 1
    env.close()


def test_an_env_without_the_hook_refuses_the_dimension_naming_itself_and_what_it_takes(gravity):
    with pytest.raises(ValueError, match=r"ObjectSwapEnv does not support the gravity perturbation; it takes "
                                         r"camera, robot, language, light, background, noise, layout$"):
        ObjectSwapEnv(perturbation="gravity:1")
    env = ObjectSwapEnv()
    with pytest.raises(ValueError, match="ObjectSwapEnv does not support the gravity perturbation"):
        env.reset(seed=0, options={"perturbation": "gravity:2"})
    env.close()


def test_shell_game_refuses_what_it_has_no_hook_for(gravity):
    """``_check_perturbation`` of ShellGameTouch (no Vulkan device needed: the check is the class's)."""
    from tfp_bench.envs.shell_game import env as shell

    assert shell.PERTURBATIONS == DIMENSIONS   # a hook for each of the seven
    assert shell._check_perturbation(Perturbation("layout", 2)) == Perturbation("layout", 2)
    assert shell._check_perturbation(None) is None
    with pytest.raises(ValueError, match=r"ShellGameTouchEnv does not support the gravity perturbation; it takes "
                                         r"camera, robot, language, light, background, noise, layout"):
        shell._check_perturbation(Perturbation("gravity", 1))


def test_the_a1_tasks_take_every_dimension_but_layout_where_the_layout_is_the_timing():
    assert ObjectSwapEnv.perturbation_dims() == DIMENSIONS
    assert OccludedInterceptEnv.perturbation_dims() == tuple(d for d in DIMENSIONS if d != "layout")
    with pytest.raises(ValueError, match=r"OccludedInterceptEnv does not support the layout perturbation \(its "
                                         r"layout is part of the task's timing\); it takes camera, robot, language, "
                                         r"light, background, noise$"):
        OccludedInterceptEnv.check_perturbation(Perturbation("layout", 1))


def test_the_base_owns_language_and_noise_and_refuses_the_rest():
    class Bare(TaskEnv):
        pass

    assert Bare.perturbation_dims() == ("language", "noise")
    with pytest.raises(ValueError, match="Bare does not support the camera perturbation; it takes language, noise"):
        Bare.check_perturbation(Perturbation("camera", 1))
