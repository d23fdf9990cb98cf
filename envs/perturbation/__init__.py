"""The perturbation layer (LIBERO-plus's seven dimensions at run time): seeded, in
physical units, on the benchmark's own envs. ``gym.make(id, perturbation="noise:3")``
perturbs every episode; ``reset(options={"perturbation": ...})`` one. See ``spec.py`` for
the dimensions and their magnitudes."""

from .episode import EpisodePerturbation
from .spec import DIMENSIONS, IMAGE_DIMENSIONS, LAYOUT_KINDS, LEVELS, Perturbation, draw, parse_perturbation

__all__ = ["DIMENSIONS", "IMAGE_DIMENSIONS", "LAYOUT_KINDS", "LEVELS", "EpisodePerturbation", "Perturbation", "draw",
           "parse_perturbation"]
