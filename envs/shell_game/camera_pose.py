"""The camera dimension on ShellGameTouch: ManiSkill's static ``base_camera`` orbited
about the point its optical axis meets the table, by SAPIEN's camera pose (x forward)."""

from __future__ import annotations

from typing import Any

import numpy as np


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Product of two (w, x, y, z) quaternions."""
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def _axis_quat(axis: np.ndarray, angle: float) -> np.ndarray:
    axis = np.asarray(axis, np.float64) / max(float(np.linalg.norm(axis)), 1e-12)
    return np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * axis])


def _rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    return _quat_mul(_quat_mul(q, np.concatenate([[0.0], v])), q * np.array([1, -1, -1, -1]))[1:]


def orbit(raw_pose: np.ndarray, params: dict[str, Any], table_z: float = 0.0) -> np.ndarray:
    """(7,) [x, y, z, qw, qx, qy, qz] camera pose ``raw_pose`` orbited as ``params`` of the
    camera dimension say (azimuth, elevation, distance scale about the table point it
    looks at).

    Example:
        >>> p = np.array([0.3, 0.0, 0.6, 0.9013, 0.0, 0.4332, 0.0])
        >>> out = orbit(p, {"azimuth_deg": 0.0, "elevation_deg": 0.0, "distance_scale": 1.0})
        >>> bool(np.allclose(out, p, atol=1e-4))
        True
    """
    pos, q0 = np.asarray(raw_pose[:3], np.float64), np.asarray(raw_pose[3:], np.float64)
    q0 = q0 / np.linalg.norm(q0)
    fwd = _rotate(q0, np.array([1.0, 0.0, 0.0]))
    t = (table_z - pos[2]) / fwd[2] if fwd[2] < -1e-6 else 1.0
    pivot = pos + max(t, 0.1) * fwd
    v = pos - pivot
    horiz = np.cross([0.0, 0.0, 1.0], v)
    q = _quat_mul(_axis_quat([0.0, 0.0, 1.0], np.deg2rad(params["azimuth_deg"])),
                  _axis_quat(horiz, -np.deg2rad(params["elevation_deg"])))
    new_pos = pivot + params["distance_scale"] * _rotate(q, v)
    return np.concatenate([new_pos, _quat_mul(q, q0)])
