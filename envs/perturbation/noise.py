"""Image corruptions of the ``noise`` dimension: numpy only, any image size, any leading
batch dims, applied to every frame of the static camera.

Strengths scale with the image width (the unit is a pixel at 128 px), so a level means
the same blur on a 64 px and a 256 px camera.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from .spec import NOISE_KINDS


def corrupt(images: np.ndarray, kind: str, magnitude: float, angle_deg: float = 0.0,
            rng: np.random.Generator | None = None) -> np.ndarray:
    """(..., H, W, 3) uint8 images corrupted by ``kind`` at ``magnitude`` (see ``spec.py``:
    gaussian noise std as a fraction of 255; blur sigma or motion length in pixels at 128
    px width). Gaussian noise draws from ``rng``.

    Example:
        >>> img = np.zeros((8, 8, 3), np.uint8); img[:, 4:] = 200
        >>> out = corrupt(img, "gaussian_blur", 1.0 * 128 / 8)
        >>> out.shape, out.dtype, bool(0 < out[0, 3, 0] < 200)
        ((8, 8, 3), dtype('uint8'), True)
    """
    a = np.asarray(images)
    if a.dtype != np.uint8 or a.ndim < 3 or a.shape[-1] != 3:
        raise ValueError(f"images must be uint8 (..., H, W, 3), got {a.dtype} {a.shape}")
    if kind not in NOISE_KINDS:
        raise ValueError(f"noise kind must be one of {', '.join(NOISE_KINDS)}, got {kind!r}")
    px = float(magnitude) * a.shape[-2] / 128.0
    x = a.astype(np.float32)
    if kind == "gaussian_noise":
        if rng is None:
            raise ValueError("gaussian noise needs the episode's rng")
        x = x + rng.standard_normal(x.shape, dtype=np.float32) * np.float32(255.0 * magnitude)
    elif kind == "gaussian_blur":
        x = _blur_axis(_blur_axis(x, px, axis=-3), px, axis=-2)
    else:
        x = _motion(x, px, np.deg2rad(angle_deg))
    return np.clip(np.rint(x), 0, 255).astype(np.uint8)


@lru_cache(maxsize=32)
def _blur_matrix(n: int, sigma: float) -> np.ndarray:
    """(n, n) float32 matrix of a 1-D gaussian blur with edges repeated: row i holds the
    weights of the pixels that output pixel i averages."""
    r = max(1, int(np.ceil(3 * sigma)))
    w = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma) ** 2)
    w /= w.sum()
    k = np.zeros((n, n), np.float64)
    rows = np.arange(n)
    for off, wi in zip(range(-r, r + 1), w):
        np.add.at(k, (rows, np.clip(rows + off, 0, n - 1)), wi)
    return k.astype(np.float32)


def _blur_axis(x: np.ndarray, sigma: float, axis: int) -> np.ndarray:
    """Gaussian blur along image axis -3 (rows) or -2 (columns), edges repeated, as one
    matrix product (BLAS: the cost does not grow with sigma)."""
    if sigma <= 1e-3:
        return x
    moved = np.moveaxis(x, axis, -3)                      # (..., N, M, 3)
    n = moved.shape[-3]
    flat = moved.reshape(*moved.shape[:-3], n, -1)
    out = (_blur_matrix(n, round(float(sigma), 6)) @ flat).reshape(moved.shape)
    return np.moveaxis(out, -3, axis)


def _motion(x: np.ndarray, length: float, angle: float) -> np.ndarray:
    """The mean of the image shifted along a line of ``length`` px at ``angle``, at
    sub-pixel offsets (bilinear), edges repeated."""
    if length <= 1e-3:
        return x
    k = max(2, int(np.ceil(length)) + 1)
    h, w = x.shape[-3], x.shape[-2]
    r = int(np.ceil(length / 2)) + 1
    xp = np.pad(x, [(0, 0)] * (x.ndim - 3) + [(r, r), (r, r), (0, 0)], mode="edge")
    weights: dict[tuple[int, int], float] = {}   # integer offset -> weight (the bilinear taps, merged)
    for t in np.linspace(-length / 2, length / 2, k):
        dy, dx = t * np.sin(angle), t * np.cos(angle)
        y0, x0 = int(np.floor(dy)), int(np.floor(dx))
        fy, fx = dy - y0, dx - x0
        for oy, wy in ((0, 1 - fy), (1, fy)):
            for ox, wx in ((0, 1 - fx), (1, fx)):
                if wy * wx > 0:
                    weights[(y0 + oy, x0 + ox)] = weights.get((y0 + oy, x0 + ox), 0.0) + wy * wx / k
    out = np.zeros_like(x)
    for (oy, ox), wt in weights.items():
        out += np.float32(wt) * xp[..., r + oy:r + oy + h, r + ox:r + ox + w, :]
    return out
