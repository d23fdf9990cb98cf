"""Headless OpenGL backend selection for MuJoCo, done once before ``mujoco`` loads.

MuJoCo reads ``MUJOCO_GL`` when it is first imported, so this module must run before
that. It keeps a value the user set, else picks EGL when ``libEGL`` loads, else OSMesa
when ``libOSMesa`` loads, else leaves the choice to MuJoCo (GLFW needs a display).
Both EGL (Mesa llvmpipe) and OSMesa were found to give identical pixels on the set-up's Debian 12 machine
(no test checks it).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import sys

_CANDIDATES: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("egl", ("libEGL.so.1", "libEGL.so")),
    ("osmesa", ("libOSMesa.so.8", "libOSMesa.so.6", "libOSMesa.so")),
)


def _loadable(names: tuple[str, ...]) -> bool:
    for name in names:
        try:
            ctypes.CDLL(name)
            return True
        except OSError:
            continue
    found = ctypes.util.find_library(names[0].split(".so")[0].removeprefix("lib"))
    return found is not None


def choose_gl_backend() -> str | None:
    """Set ``MUJOCO_GL`` (and PyOpenGL's platform) for headless rendering.

    Returns the backend in force, or None when none was found and MuJoCo picks.
    A value already in the environment is respected; if ``mujoco`` was imported
    before this ran, the environment is left alone.
    """
    if os.environ.get("MUJOCO_GL"):
        return os.environ["MUJOCO_GL"]
    if "mujoco" in sys.modules:
        return None
    for backend, libs in _CANDIDATES:
        if _loadable(libs):
            os.environ["MUJOCO_GL"] = backend
            os.environ.setdefault("PYOPENGL_PLATFORM", backend)
            return backend
    return None


GL_BACKEND: str | None = choose_gl_backend()
