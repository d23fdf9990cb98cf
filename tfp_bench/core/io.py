"""Atomic file writes: a reader (or a run killed mid-write) never sees half a file.

A write goes to a hidden temporary file beside its target (``.<name>.<random>.tmp``) and
is renamed over the target once it is on disk; a write killed before the rename leaves
only that temporary file, which :func:`remove_stray_temps` clears away.
"""

from __future__ import annotations

import json
import os
import secrets
from pathlib import Path
from typing import Any

TEMP_SUFFIX = ".tmp"


def _create_temp(path: Path) -> tuple[Path, int]:
    """A new temporary file beside ``path`` and its descriptor. Created with mode 0o666,
    so the umask applies, as it does to a file made by ``open(path, "w")``."""
    for _ in range(100):
        tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}{TEMP_SUFFIX}")
        try:
            return tmp, os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        except FileExistsError:
            continue
    raise FileExistsError(f"cannot create a temporary file beside {path}: 100 random names were all taken")


def write_text_atomic(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` whole or not at all; the folder is created if
    missing. The file gets the permissions ``open(path, "w")`` gives a new file (0o666
    less the umask), also when it replaces an existing one."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp, fd = _create_temp(path)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def write_json_atomic(path: str | os.PathLike, data: Any) -> Path:
    return write_text_atomic(path, json.dumps(data, indent=2, sort_keys=True) + "\n")


def remove_stray_temps(folder: str | os.PathLike) -> list[Path]:
    """Delete the temporary files that writes killed before their rename left in
    ``folder`` (not its subfolders); return their paths. Only call this while no write
    into ``folder`` can be under way."""
    removed = []
    for p in sorted(Path(folder).glob(f".*{TEMP_SUFFIX}")):
        if p.is_file() and not p.is_symlink():
            p.unlink(missing_ok=True)
            removed.append(p)
    return removed


def canonical_json(data: Any) -> str:
    """Key-sorted compact JSON, the input of config hashes."""
    return json.dumps(data, sort_keys=True, separators=(",", ":"))


def claim_output(path: str | os.PathLike, what: str, is_ours: Any, replace: bool = False) -> Path:
    """``path`` as the place to write a ``what`` (a dataset folder, a checkpoint file), or
    ValueError before anything is written: a path that exists must hold a ``what`` this tool
    made (``is_ours(path)``; an empty folder counts as free) and is overwritten only with
    ``replace``; anything else there is never touched, ``replace`` or not.

    Example:
        >>> import tempfile
        >>> d = Path(tempfile.mkdtemp()); _ = (d / "notes.txt").write_text("mine")
        >>> claim_output(d, "dataset", lambda p: False)
        Traceback (most recent call last):
        ...
        ValueError: ... exists and is not a tfp-bench dataset; nothing was written (choose a new or empty path)
    """
    path = Path(path)
    if not path.exists() and not path.is_symlink():
        return path
    if path.is_dir() and not path.is_symlink() and not any(path.iterdir()):
        return path
    if path.is_symlink() or not is_ours(path):
        raise ValueError(f"{path} exists and is not a tfp-bench {what}; nothing was written "
                         "(choose a new or empty path)")
    if not replace:
        raise ValueError(f"{path} already holds a tfp-bench {what}; pass --replace (replace=True) to overwrite it")
    return path
