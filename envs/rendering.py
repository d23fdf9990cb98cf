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


# --------------------------------------------------------------- fork safety
# An OpenGL context (EGL or OSMesa) does not survive fork(): a child that makes a context
# after its parent made one hangs inside the driver (Gymnasium's AsyncVectorEnv and
# TorchRL's ParallelEnv fork by default on Linux). Every place that makes a context records
# it here first; a child forked after that refuses to make one, with the way out.
_made_context = False
_forked_after_context = False

FORK_REFUSAL = ("this process was forked after its parent made an OpenGL context ({what} needs one, and a context "
                "made after fork() hangs in the driver). Use spawned workers, with the env id's module prefix so "
                "each worker registers the envs: gym.make_vec('tfp_bench:TFP/...', num_envs, vectorization_mode="
                "'async', vector_kwargs={{'context': 'spawn'}}), or TorchRL's ParallelEnv with "
                "mp_start_method='spawn'; a state-mode A1 env makes no context and forks freely")


def _after_fork_in_child() -> None:
    global _forked_after_context
    _forked_after_context = _forked_after_context or _made_context


os.register_at_fork(after_in_child=_after_fork_in_child)


def claim_gl_context(what: str) -> None:
    """Call before making an OpenGL context (``what`` names who makes it): RuntimeError in a
    process forked after its parent made one (``FORK_REFUSAL``), else record that this
    process now has one."""
    global _made_context
    if _forked_after_context:
        raise RuntimeError(FORK_REFUSAL.format(what=what))
    _made_context = True
