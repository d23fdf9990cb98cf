"""The contract every tfp-bench env keeps, whatever its simulator: :class:`TaskEnv`.

It owns what the A1 tasks (``a1/base.py``), ShellGameTouch (``shell_game/env.py``) and
the LIBERO suites (``libero/env.py``) used to repeat:

- seeding: the ``reset`` seed rule (``inputs.check_seed``), Gymnasium's ``np_random``,
  and the episode seed an unseeded reset draws where the backend needs one;
- the reset options check (``inputs.check_options``; the ``perturbation`` option is
  everyone's, the backend lists its own in ``valid_options``);
- perturbation dispatch: the constructor's and the option's ``"dim:level"`` parsed and
  checked, the episode's parameters drawn (``EpisodePerturbation``), and one hook per
  dimension called, ``_perturb_<dim>(p)``. A dimension the env has no hook for (a
  missing method, or one set to None) is refused with a ValueError naming the env and
  the dimensions it takes. ``language`` and ``noise`` have their hooks here (they need
  nothing from a simulator); the backends implement the others;
- the instruction: the ``instruction`` modes (``spaces.INSTRUCTION_MODES``: the
  observation entry and its space) and the language perturbation's paraphrase;
- the info forms (``spaces.INFO_MODES``): ``info="numeric"`` turns ``failure_tag`` into
  its code after the backend's ``_numeric_info`` and checks every value is a number;
  ``info["perturbation"]`` on a perturbed reset.

A backend calls, inside its ``reset``: :meth:`_begin_reset` (checks, before any work),
:meth:`_seed_episode`, :meth:`_draw_perturbation`, and :meth:`_apply_perturbation` at
the point of its reset where its hooks can act (each hook may act there or leave a note
for a later step of the reset); then :meth:`_info_form` and :meth:`_reset_info` on the
info and :meth:`_finish_observation` on each observation. docs/extending.md shows how to
add a dimension, a task and a simulator.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
from gymnasium import spaces

from .inputs import check_options, check_seed
from .perturbation import EpisodePerturbation, Perturbation, dimensions, parse_perturbation
from .spaces import (INFO_MODES, INSTRUCTION_MODES, check_choice, check_numeric_info, failure_code, instruction_entry,
                     instruction_entry_space)


class TaskEnv(gym.Env):
    """Base class of every tfp-bench env (see the module docstring for what it owns)."""

    #: reset options the env accepts besides ``perturbation``
    valid_options: tuple[str, ...] = ()
    #: the arm's joint count (the robot dimension's offset has this many entries)
    n_joints: int = 0
    #: the layout kinds the env applies (``perturbation.LAYOUT_KINDS``)
    layout_kinds: tuple[str, ...] = ("shift",)
    #: the observation key of the static camera the noise dimension corrupts
    static_camera: str = "front_rgb"
    #: an unseeded reset draws its episode seed below this from ``np_random`` (None: it
    #: draws none, and the perturbation takes fresh entropy)
    episode_seed_end: int | None = None

    # ------------------------------------------------------------ construction
    def _init_contract(self, instruction: str, info: str) -> None:
        """Check and keep the ``instruction`` and ``info`` modes (first, before any work)."""
        self.instruction_mode = check_choice("instruction", instruction, INSTRUCTION_MODES)
        self.info_mode = check_choice("info", info, INFO_MODES)
        self._perturbed = EpisodePerturbation.none()
        self._paraphrase: str | None = None

    def _init_perturbation(self, perturbation: Any) -> None:
        #: the perturbation every reset applies (``"dim:level"``; ``reset(options=
        #: {"perturbation": ...})`` overrides it for one episode), see ``envs/perturbation``
        self.perturbation = self.check_perturbation(parse_perturbation(perturbation))

    # ----------------------------------------------------------- perturbations
    @classmethod
    def perturbation_dims(cls) -> tuple[str, ...]:
        """The dimensions this env takes: those of the spec table it has a hook for."""
        return tuple(d for d in dimensions() if getattr(cls, f"_perturb_{d}", None) is not None)

    @classmethod
    def check_perturbation(cls, p: Perturbation | None) -> Perturbation | None:
        """``p``, or ValueError when this env has no hook for its dimension."""
        if p is not None and p.dim not in cls.perturbation_dims():
            why = cls._refusal_reason(p.dim)
            raise ValueError(f"{cls.__name__} does not support the {p.dim} perturbation"
                             f"{f' ({why})' if why else ''}; it takes {', '.join(cls.perturbation_dims())}")
        return p

    @classmethod
    def _refusal_reason(cls, dim: str) -> str:
        """Why the env has no hook for ``dim`` (said in the refusal), or ''."""
        return ""

    def _draw_perturbation(self, perturbation: Perturbation | None, seed: int | None) -> EpisodePerturbation:
        """The episode's perturbation (its parameters drawn from the episode seed, or from
        ``np_random`` on an unseeded reset)."""
        self._perturbed = EpisodePerturbation.draw(perturbation, seed, n_joints=self.n_joints,
                                                   layout_kinds=self.layout_kinds, np_random=self.np_random)
        return self._perturbed

    def _apply_perturbation(self, pert: EpisodePerturbation) -> None:
        """Clear the last episode's paraphrase, then call the hook of ``pert``'s dimension."""
        self._perturbed = pert
        self._paraphrase = None
        if pert.dim is not None:
            getattr(self, f"_perturb_{pert.dim}")(pert)

    def _perturb_language(self, p: EpisodePerturbation) -> None:
        """The language dimension: the episode's instruction is a paraphrase of the task's."""
        self._paraphrase = p.instruction(self.task_instruction())

    def _perturb_noise(self, p: EpisodePerturbation) -> None:
        """The noise dimension: nothing at reset; :meth:`_finish_observation` corrupts the
        static camera's every frame."""

    # --------------------------------------------------------------- instruction
    def task_instruction(self) -> str:
        """The task's own instruction for the current episode (the backend's)."""
        raise NotImplementedError

    @property
    def instruction(self) -> str:
        """The episode's instruction (paraphrased under the language perturbation)."""
        return self._paraphrase if self._paraphrase is not None else self.task_instruction()

    def _add_instruction_space(self, obs: dict[str, spaces.Space]) -> dict[str, spaces.Space]:
        entry = instruction_entry_space(self.instruction_mode)
        if entry is not None:
            obs["instruction"] = entry
        return obs

    def _add_instruction(self, obs: dict[str, Any]) -> dict[str, Any]:
        if self.instruction_mode != "none":
            obs["instruction"] = instruction_entry(self.instruction_mode, self.instruction)
        return obs

    def _finish_observation(self, obs: dict[str, Any]) -> dict[str, Any]:
        """The static camera's frame corrupted under ``noise``, and the instruction entry."""
        if self.static_camera in obs:
            obs[self.static_camera] = self._perturbed.corrupt(obs[self.static_camera])
        return self._add_instruction(obs)

    # ------------------------------------------------------------------- reset
    def _begin_reset(self, seed: Any, options: Any) -> tuple[int | None, dict[str, Any], Perturbation | None]:
        """(seed, options without ``perturbation``, the episode's perturbation), every one
        checked before any state changes."""
        seed = check_seed(seed)
        options = check_options(options, type(self).__name__, self.valid_options + ("perturbation",))
        perturbation = self.perturbation
        if "perturbation" in options:
            perturbation = self.check_perturbation(parse_perturbation(options.pop("perturbation")))
        return seed, options, perturbation

    def _seed_episode(self, seed: int | None) -> int | None:
        """Seed ``np_random`` (Gymnasium's rule); the episode seed (drawn from ``np_random``
        when ``seed`` is None and the env has an ``episode_seed_end``)."""
        gym.Env.reset(self, seed=seed)
        if seed is None and self.episode_seed_end is not None:
            seed = int(self.np_random.integers(self.episode_seed_end))
        return seed

    # -------------------------------------------------------------------- info
    def _numeric_info(self, info: dict[str, Any]) -> dict[str, Any]:
        """The backend's part of the numeric info form (its structured values as numbers)."""
        return info

    def _info_form(self, info: dict[str, Any]) -> dict[str, Any]:
        """``info`` in the env's ``info`` mode."""
        if self.info_mode == "numeric":
            info = self._numeric_info(info)
            info["failure_tag"] = failure_code(info["failure_tag"])
            info = check_numeric_info(info, type(self).__name__)
        return info

    def _reset_info(self, info: dict[str, Any]) -> dict[str, Any]:
        """The reset's info: ``info`` plus ``perturbation`` after a perturbed reset."""
        if self._perturbed.dim is None:
            return info
        return {**info, "perturbation": self._perturbed.info(self.info_mode)}


__all__ = ["TaskEnv"]
