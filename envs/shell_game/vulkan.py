"""Whether SAPIEN (ManiSkill's renderer) finds a Vulkan device: it needs one even for
state observations. Probed once per process, in a subprocess, so that a missing or
broken driver gives a clear error instead of a crash inside SAPIEN."""

from __future__ import annotations

import functools
import subprocess
import sys

HOW_TO_FIX = ("SAPIEN needs a Vulkan device even for state observations. With an NVIDIA GPU, install its "
              "driver. Without one (CPU only, Debian 12): as root, add 'deb http://deb.debian.org/debian "
              "bookworm-backports main' to /etc/apt/sources.list.d/, apt-get update, then apt-get install -y -t "
              "bookworm-backports mesa-vulkan-drivers (Mesa >= 25 lavapipe; bash scripts/setup.sh does this "
              "when run as root). Then check with: tfp-bench doctor")

_PROBE = "import sapien; print(sapien.render.RenderSystem().device)"


@functools.lru_cache(maxsize=1)
def vulkan_device() -> tuple[bool, str]:
    """(found, the device's name or why not)."""
    try:
        import sapien  # noqa: F401
    except ImportError:
        return False, "sapien is not installed (pip install -e '.[maniskill]')"
    try:
        proc = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True, timeout=120)
    except subprocess.TimeoutExpired:
        return False, "creating a SAPIEN render system did not finish within 120 s"
    if proc.returncode == 0:
        return True, proc.stdout.strip().splitlines()[-1] if proc.stdout.strip() else "device found"
    lines = [ln for ln in (proc.stderr or proc.stdout).strip().splitlines() if ln.strip()]
    return False, lines[-1] if lines else f"probe exited with status {proc.returncode}"


def require_vulkan() -> None:
    """Return if SAPIEN has a Vulkan device; otherwise RuntimeError saying what to do."""
    found, why = vulkan_device()
    if not found:
        raise RuntimeError(f"TFP/ShellGameTouch-v0 cannot start: no usable Vulkan device for SAPIEN ({why}). "
                           f"{HOW_TO_FIX}")
