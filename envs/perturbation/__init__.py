"""The perturbation layer (LIBERO-plus's seven dimensions at run time): seeded, in
physical units, on the benchmark's own envs. ``gym.make(id, perturbation="noise:3")``
perturbs every episode; ``reset(options={"perturbation": ...})`` one. See ``spec.py`` for
the dimensions and their magnitudes."""

from .episode import EpisodePerturbation
from .spec import (DIMENSION_SPECS, DIMENSIONS, IMAGE_DIMENSIONS, LAYOUT_KINDS, LEVELS, DimensionSpec, Perturbation,
                   dimension_index, dimensions, draw, parse_perturbation, register_dimension)

__all__ = ["DIMENSIONS", "DIMENSION_SPECS", "IMAGE_DIMENSIONS", "LAYOUT_KINDS", "LEVELS", "DimensionSpec",
           "EpisodePerturbation", "Perturbation", "dimension_index", "dimensions", "draw", "parse_perturbation",
           "register_dimension"]
