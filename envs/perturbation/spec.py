"""What a perturbation is: a dimension and a level, and the physical parameters a level
draws for one episode.

Levels 1-5 are bands of physical magnitude (degrees, metres, radians, pixels, RGB
distance), each level's band starting where the one below ends, so the recorded
``magnitude`` grows with the level in every draw. LIBERO-plus's levels are empirical
(its authors' difficulty bins); these are not the same numbers, and the docs say so.

| dimension | magnitude (the banded quantity) | also drawn |
|---|---|---|
| camera | static camera's orbit about its look-at point, degrees of azimuth in (5(L-1), 5L] | elevation within +-2L deg, distance x [1-0.04L, 1+0.04L] |
| robot | norm of the initial arm-joint offset, radians in (0.1(L-1), 0.1L] | its direction (uniform on the sphere) |
| language | words of the instruction replaced or reworded: L edits | which ones (the grammar in ``language.py``) |
| light | relative change of every light's brightness in (0.1(L-1), 0.1L] | darker or brighter, the key light tilted up to 6L deg |
| background | RGB distance (0-1 per channel) of the table's and floor's new colours in (0.1(L-1), 0.1L] | the colour direction |
| noise | corruption strength of the static camera's image (see ``noise.py``) | the corruption: gaussian noise, gaussian, motion, zoom or glass blur, or fog |
| layout | shift of the task's whole layout, metres in (0.01(L-1), 0.01L]; or, where the scene can be rebuilt (LIBERO), L distractor objects | its direction; the kind (shift or distractors, even odds where both apply) |

Every draw comes from the episode's own stream (``PERTURB_STREAM``), independent of the
env's, the expert's and the executor's: the same seed gives the same parameters.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from tfp_bench.core.seeds import PERTURB_STREAM

DIMENSIONS: tuple[str, ...] = ("camera", "robot", "language", "light", "background", "noise", "layout")
LEVELS: tuple[int, ...] = (1, 2, 3, 4, 5)
#: the kinds of the layout dimension: the whole layout shifted, or distractor objects
#: added (only where an env can rebuild its scene, LIBERO's)
LAYOUT_KINDS: tuple[str, ...] = ("shift", "distractors")
#: the dimensions that change what a camera sees (state-track agents are blind to them)
IMAGE_DIMENSIONS: frozenset[str] = frozenset({"camera", "light", "background", "noise"})
#: LIBERO-plus's five ImageNet-C corruptions of the static camera (motion, gaussian, zoom
#: and glass blur, fog) and gaussian pixel noise
NOISE_KINDS: tuple[str, ...] = ("gaussian_noise", "gaussian_blur", "motion_blur", "zoom_blur", "fog", "glass_blur")
#: per noise kind: (unit, magnitude per level); gaussian noise is the pixel std and fog
#: the fractal's amplitude as fractions of 255, zoom blur the largest zoom minus 1, the
#: other blurs' sigma, length or pixel displacement in pixels at 128 px width (scaled to
#: the image's width)
NOISE_SCALE: dict[str, tuple[str, float]] = {"gaussian_noise": ("fraction of 255", 0.03),
                                             "gaussian_blur": ("px at 128 px width", 0.6),
                                             "motion_blur": ("px at 128 px width", 2.0),
                                             "zoom_blur": ("zoom factor - 1", 0.06),
                                             "fog": ("fraction of 255", 0.12),
                                             "glass_blur": ("px at 128 px width", 0.8)}


@dataclass(frozen=True)
class Perturbation:
    """One perturbation condition.

    Attributes:
        dim: one of ``DIMENSIONS``.
        level: one of ``LEVELS``.
    """

    dim: str
    level: int

    def __post_init__(self) -> None:
        if self.dim not in DIMENSION_SPECS:
            raise ValueError(f"perturbation dimension must be one of {', '.join(DIMENSION_SPECS)}, got {self.dim!r}")
        if isinstance(self.level, bool) or not isinstance(self.level, (int, np.integer)) or self.level not in LEVELS:
            raise ValueError(f"perturbation level must be an integer 1-5, got {self.level!r}")

    @property
    def name(self) -> str:
        """``dim:level``, the form ``parse_perturbation`` reads."""
        return f"{self.dim}:{int(self.level)}"

    def rng(self, seed: int) -> np.random.Generator:
        """The episode's perturbation stream (one per dimension, so two dimensions at one
        seed draw independently)."""
        ss = np.random.SeedSequence([int(seed), PERTURB_STREAM, dimension_index(self.dim)])
        return np.random.default_rng(ss)


def parse_perturbation(value: Any) -> Perturbation | None:
    """A ``Perturbation`` from ``"dim:level"`` (or a ``Perturbation``, or None for none).

    Example:
        >>> parse_perturbation("camera:3"), parse_perturbation(None)
        (Perturbation(dim='camera', level=3), None)
    """
    if value is None or isinstance(value, Perturbation):
        return value
    if not isinstance(value, str) or value.count(":") != 1:
        raise ValueError(f"perturbation must be 'DIM:LEVEL' with DIM one of {', '.join(DIMENSION_SPECS)} and LEVEL "
                         f"1-5 (for example 'noise:3'), or None; got {value!r}")
    dim, level = value.split(":")
    if not (level.strip().isascii() and level.strip().isdigit()):
        raise ValueError(f"perturbation level must be an integer 1-5, got {level!r} in {value!r}")
    return Perturbation(dim.strip(), int(level))


def recolour(rgb: np.ndarray, distance: float, direction: np.ndarray) -> np.ndarray:
    """(3,) colour at exactly ``distance`` from ``rgb`` (channels in [0, 1]) along
    ``direction``, each channel's step reversed where it would leave [0, 1] (exact for
    distances up to 0.5).

    Example:
        >>> c = recolour(np.array([0.9, 0.5, 0.1]), 0.3, np.array([1.0, 0.0, -1.0]) / np.sqrt(2))
        >>> round(float(np.linalg.norm(c - [0.9, 0.5, 0.1])), 3), bool(((c >= 0) & (c <= 1)).all())
        (0.3, True)
    """
    step = distance * np.asarray(direction, np.float64)
    out = rgb + step
    flip = (out < 0) | (out > 1)
    out[flip] = rgb[flip] - step[flip]
    return np.clip(out, 0.0, 1.0)


def _band(rng: np.random.Generator, level: int, step: float) -> float:
    """A magnitude uniform in (step (L-1), step L]."""
    return float(step * (level - rng.uniform(0.0, 1.0)))


def _unit(rng: np.random.Generator, n: int) -> np.ndarray:
    v = rng.standard_normal(n)
    return v / max(float(np.linalg.norm(v)), 1e-12)


def _draw_camera(rng: np.random.Generator, L: int, n_joints: int, layout_kinds: tuple[str, ...]) -> dict[str, Any]:
    az = _band(rng, L, 5.0) * rng.choice([-1.0, 1.0])
    return dict(magnitude=abs(az), unit="deg azimuth", azimuth_deg=az,
                elevation_deg=float(rng.uniform(-2.0 * L, 2.0 * L)),
                distance_scale=float(rng.uniform(1 - 0.04 * L, 1 + 0.04 * L)))


def _draw_robot(rng: np.random.Generator, L: int, n_joints: int, layout_kinds: tuple[str, ...]) -> dict[str, Any]:
    if n_joints < 1:
        raise ValueError("the robot perturbation needs the arm's joint count")
    r = _band(rng, L, 0.1)
    return dict(magnitude=r, unit="rad (joint-offset norm)", direction=_unit(rng, n_joints).tolist())


def _draw_language(rng: np.random.Generator, L: int, n_joints: int, layout_kinds: tuple[str, ...]) -> dict[str, Any]:
    return dict(magnitude=L, unit="edits", edit_seed=int(rng.integers(2**31)))


def _draw_light(rng: np.random.Generator, L: int, n_joints: int, layout_kinds: tuple[str, ...]) -> dict[str, Any]:
    change = _band(rng, L, 0.1)
    sign = float(rng.choice([-1.0, 1.0]))
    return dict(magnitude=change, unit="relative brightness change", scale=1.0 + sign * change,
                tilt_deg=float(rng.uniform(0.0, 6.0 * L)), tilt_azimuth_deg=float(rng.uniform(0.0, 360.0)))


def _draw_background(rng: np.random.Generator, L: int, n_joints: int,
                     layout_kinds: tuple[str, ...]) -> dict[str, Any]:
    d = _band(rng, L, 0.1)
    return dict(magnitude=d, unit="RGB distance", directions=[_unit(rng, 3).tolist(), _unit(rng, 3).tolist()])


def _draw_noise(rng: np.random.Generator, L: int, n_joints: int, layout_kinds: tuple[str, ...]) -> dict[str, Any]:
    kind = NOISE_KINDS[int(rng.integers(len(NOISE_KINDS)))]
    unit, step = NOISE_SCALE[kind]
    return dict(magnitude=_band(rng, L, step), unit=unit, kind=kind,
                angle_deg=float(rng.uniform(0.0, 180.0)), frame_seed=int(rng.integers(2**31)))


def _draw_layout(rng: np.random.Generator, L: int, n_joints: int, layout_kinds: tuple[str, ...]) -> dict[str, Any]:
    s = _band(rng, L, 0.01)
    a = float(rng.uniform(0.0, 2 * np.pi))
    bad = [k for k in layout_kinds if k not in LAYOUT_KINDS]
    if not layout_kinds or bad:
        raise ValueError(f"layout kinds must be a non-empty subset of {LAYOUT_KINDS}, got {layout_kinds!r}")
    kind = layout_kinds[int(rng.integers(len(layout_kinds)))] if len(layout_kinds) > 1 else layout_kinds[0]
    if kind == "distractors":
        return dict(magnitude=L, unit="distractor objects", kind=kind, distractor_seed=int(rng.integers(2**31)))
    out: dict[str, Any] = dict(magnitude=s, unit="m (layout shift)", shift=[float(s * np.cos(a)), float(s * np.sin(a))])
    if len(layout_kinds) > 1:
        out["kind"] = kind
    return out


#: A draw function: ``(rng, level, n_joints, layout_kinds) -> params`` (JSON-ready, with
#: ``magnitude`` and ``unit``; ``dim`` and ``level`` are put first by :func:`draw`).
DrawFn = Callable[[np.random.Generator, int, int, tuple[str, ...]], dict[str, Any]]


@dataclass(frozen=True)
class DimensionSpec:
    """One perturbation dimension: its name, how a level draws its parameters, and
    whether it changes what a camera sees. Each env applies it in its
    ``_perturb_<name>(episode_perturbation)`` hook (``envs/base.py``); an env without
    the hook refuses the dimension."""

    name: str
    draw: DrawFn
    image: bool = False


#: The table of dimensions, one row each (the order fixes each one's index: the
#: perturbation stream and the numeric info use it, so rows are only ever appended).
#: A new dimension is a row here (:func:`register_dimension`) plus a hook per backend.
DIMENSION_SPECS: dict[str, DimensionSpec] = {spec.name: spec for spec in (
    DimensionSpec("camera", _draw_camera, image=True),
    DimensionSpec("robot", _draw_robot),
    DimensionSpec("language", _draw_language),
    DimensionSpec("light", _draw_light, image=True),
    DimensionSpec("background", _draw_background, image=True),
    DimensionSpec("noise", _draw_noise, image=True),
    DimensionSpec("layout", _draw_layout),
)}
if tuple(DIMENSION_SPECS) != DIMENSIONS or IMAGE_DIMENSIONS != {d.name for d in DIMENSION_SPECS.values() if d.image}:
    raise AssertionError("DIMENSIONS and IMAGE_DIMENSIONS must name the built-in rows of DIMENSION_SPECS")


def register_dimension(spec: DimensionSpec) -> DimensionSpec:
    """Append a dimension row to ``DIMENSION_SPECS`` (ValueError if the name is taken)."""
    if spec.name in DIMENSION_SPECS:
        raise ValueError(f"perturbation dimension {spec.name!r} is already registered")
    if not spec.name.isidentifier():
        raise ValueError(f"a perturbation dimension's name must be an identifier, got {spec.name!r}")
    DIMENSION_SPECS[spec.name] = spec
    return spec


def dimensions() -> tuple[str, ...]:
    """Every registered dimension, in table order (``DIMENSIONS`` plus any added at run time)."""
    return tuple(DIMENSION_SPECS)


def dimension_index(dim: str) -> int:
    """The row index of ``dim`` (its perturbation stream and numeric-info code)."""
    return dimensions().index(dim)


def draw(p: Perturbation, rng: np.random.Generator, n_joints: int = 0,
         layout_kinds: tuple[str, ...] = ("shift",)) -> dict[str, Any]:
    """The physical parameters of one episode (JSON-ready), ``dim``, ``level`` and
    ``magnitude`` first. ``n_joints``: the arm's joint count (robot). ``layout_kinds``:
    the layout kinds the env can apply (``LAYOUT_KINDS``); with more than one, the kind
    is drawn after the shift (so the shift of an env with one kind is the same draw).

    Example:
        >>> rng = Perturbation("light", 2).rng(7)
        >>> d = draw(Perturbation("light", 2), rng)
        >>> d["dim"], 0.1 < d["magnitude"] <= 0.2, d["unit"]
        ('light', True, 'relative brightness change')
    """
    L = int(p.level)
    out: dict[str, Any] = {"dim": p.dim, "level": L}
    out.update(DIMENSION_SPECS[p.dim].draw(rng, L, n_joints, layout_kinds))
    return out
