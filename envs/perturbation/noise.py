"""Image corruptions of the ``noise`` dimension: numpy only, any image size, any leading
batch dims, applied to every frame of the static camera. The kinds are LIBERO-plus's
(ImageNet-C's motion, gaussian, zoom and glass blur and fog) and gaussian pixel noise,
written here as array operations with the episode's own random stream (the originals
draw from NumPy's global one, and their glass blur only takes 224 px images).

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
    gaussian noise std and fog amplitude as fractions of 255; zoom blur's largest zoom
    minus 1; blur sigma, motion length or glass displacement in pixels at 128 px width).
    Gaussian noise, fog and glass blur draw from ``rng``.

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
    if kind in ("gaussian_noise", "fog", "glass_blur") and rng is None:
        raise ValueError(f"{kind} needs the episode's rng")
    if kind == "gaussian_noise":
        x = x + rng.standard_normal(x.shape, dtype=np.float32) * np.float32(255.0 * magnitude)
    elif kind == "gaussian_blur":
        x = _blur_axis(_blur_axis(x, px, axis=-3), px, axis=-2)
    elif kind == "motion_blur":
        x = _motion(x, px, np.deg2rad(angle_deg))
    elif kind == "zoom_blur":
        x = _zoom(x, float(magnitude))
    elif kind == "fog":
        x = _fog(x, float(magnitude), rng)
    else:
        x = _glass(x, px, rng)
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


@lru_cache(maxsize=64)
def _resample_matrix(n_out: int, n_in: int, zoom: float = 1.0) -> np.ndarray:
    """(n_out, n_in) float32 matrix of 1-D linear interpolation: output pixel i reads the
    input at c_in + (i - c_out) / zoom * (n_in / n_out) (c: the centres), edges repeated.
    ``zoom`` > 1 magnifies about the centre; n_out != n_in resizes."""
    src = (n_in - 1) / 2 + (np.arange(n_out) - (n_out - 1) / 2) * (n_in / n_out) / zoom
    src = np.clip(src, 0, n_in - 1)
    lo = np.floor(src).astype(int)
    hi = np.minimum(lo + 1, n_in - 1)
    f = src - lo
    m = np.zeros((n_out, n_in), np.float64)
    np.add.at(m, (np.arange(n_out), lo), 1 - f)
    np.add.at(m, (np.arange(n_out), hi), f)
    return m.astype(np.float32)


def _zoom(x: np.ndarray, strength: float) -> np.ndarray:
    """ImageNet-C's zoom blur: the mean of the image and its magnifications about the
    centre by up to 1 + strength, in steps of about 0.03 (one batched matrix product per
    image axis over all zooms)."""
    if strength <= 1e-4:
        return x
    h, w = x.shape[-3], x.shape[-2]
    rows, cols = _zoom_stack(h, w, round(float(strength), 6))     # (n, H, H), (n, W, W)
    chw = np.moveaxis(x, -1, -3)[..., None, :, :, :]              # (..., 1, 3, H, W)
    zoomed = (rows[:, None] @ chw) @ np.swapaxes(cols, -1, -2)[:, None]  # (..., n, 3, H, W)
    return np.moveaxis((chw[..., 0, :, :, :] + zoomed.sum(-4)) / np.float32(len(rows) + 1), -3, -1)


@lru_cache(maxsize=16)
def _zoom_stack(h: int, w: int, strength: float) -> tuple[np.ndarray, np.ndarray]:
    zooms = np.linspace(1.0, 1.0 + strength, max(2, int(np.ceil(strength / 0.03))) + 1)[1:]
    return (np.stack([_resample_matrix(h, h, round(float(z), 6)) for z in zooms]),
            np.stack([_resample_matrix(w, w, round(float(z), 6)) for z in zooms]))


def _fog(x: np.ndarray, amplitude: float, rng: np.random.Generator) -> np.ndarray:
    """ImageNet-C's fog: a fractal field in [0, 1] (``fog_field``, seeded from ``rng``;
    one field for all leading dims) added at ``amplitude`` x 255, then the image
    rescaled by max / (max + amplitude x 255)."""
    field = fog_field(x.shape[-3], x.shape[-2], int(rng.integers(2**31)))
    a = np.float32(255.0 * amplitude)
    peak = x.max(axis=(-3, -2, -1), keepdims=True)
    return (x + a * field[:, :, None]) * peak / (peak + a)


@lru_cache(maxsize=8)
def fog_field(h: int, w: int, seed: int) -> np.ndarray:
    """(H, W) float32 fractal in [0, 1]: octaves of uniform random grids, each twice as
    fine and half as strong, linearly upsampled (a plasma-like field). Cached: an
    episode's fog, drawn from one seed, is computed once."""
    rng = np.random.default_rng(seed)
    field = np.zeros((h, w), np.float32)
    for octave in range(1, max(2, int(np.ceil(np.log2(max(h, w))))) + 1):
        n = 2 ** octave + 1
        grid = rng.random((n, n), dtype=np.float32)
        field += 0.5 ** octave * (_resample_matrix(h, n) @ grid @ _resample_matrix(w, n).T)
    field = (field - field.min()) / max(float(field.max() - field.min()), 1e-6)
    field.setflags(write=False)
    return field


def _glass(x: np.ndarray, px: float, rng: np.random.Generator) -> np.ndarray:
    """ImageNet-C's glass blur as array operations: blur (sigma 0.4 px), every pixel
    replaced by the image read up to ``px`` pixels away (a displacement field drawn from
    ``rng``, bilinear, so sub-pixel strengths act too; the original swaps neighbours in a
    Python loop), blurred again."""
    if px <= 1e-3:
        return x
    h, w = x.shape[-3], x.shape[-2]
    sigma = 0.4 * px
    x = _blur_axis(_blur_axis(x, sigma, axis=-3), sigma, axis=-2)
    y = np.clip(np.arange(h)[:, None] + rng.uniform(-px, px, (h, w)), 0, h - 1)
    c = np.clip(np.arange(w)[None, :] + rng.uniform(-px, px, (h, w)), 0, w - 1)
    y0, c0 = np.floor(y).astype(int), np.floor(c).astype(int)
    y1, c1 = np.minimum(y0 + 1, h - 1), np.minimum(c0 + 1, w - 1)
    fy, fc = (y - y0).astype(np.float32)[:, :, None], (c - c0).astype(np.float32)[:, :, None]
    x = ((1 - fy) * ((1 - fc) * x[..., y0, c0, :] + fc * x[..., y0, c1, :])
         + fy * ((1 - fc) * x[..., y1, c0, :] + fc * x[..., y1, c1, :]))
    return _blur_axis(_blur_axis(x, sigma, axis=-3), sigma, axis=-2)
