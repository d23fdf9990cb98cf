"""Where the command line writes: one rule for every output.

Everything goes under one base folder, the working directory by default
(``tfp-bench --outputs DIR ...`` or ``TFP_BENCH_OUTPUTS=DIR`` moves all of it)::

    <base>/data/<env>__<track>__<schedule>__<N>/          expert demonstrations
    <base>/checkpoints/<env>__<track>__<agent>__<budget>__seed<k>.pt
    <base>/runs/<agent>__<env>__<track>__<schedule>[__<budget>__seed<k>]/   evaluation runs
    <base>/leaderboards/<track>/<env>/<entry>.json, LEADERBOARD.md, index.html

Each command's own flag (``--out``, ``--leaderboard-dir``, ``--root``) overrides one of
them. Nothing is written where the package is installed: the repository's committed
leaderboard is rendered by running in the repository.
"""

from __future__ import annotations

import contextlib

import os
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class Outputs:
    """The output folders under ``base``."""

    base: Path = Path(".")

    @property
    def data(self) -> Path:
        return self.base / "data"

    @property
    def checkpoints(self) -> Path:
        return self.base / "checkpoints"

    @property
    def runs(self) -> Path:
        return self.base / "runs"

    @property
    def leaderboards(self) -> Path:
        return self.base / "leaderboards"

    def dataset_dir(self, env_id: str, track: str, schedule: str, episodes: int, inject_noise: float = 0.0) -> Path:
        """``data/<env>__<track>__<schedule>__<episodes>``, then ``__noise<sigma>`` when the
        expert's actions were noise-injected."""
        name = f"{env_id.replace('/', '_')}__{track}__{schedule}__{episodes}"
        return self.data / (f"{name}__noise{inject_noise:g}" if inject_noise else name)

    def run_dir(self, agent: str, env_id: str, track: str, schedule: str, training: str | None = None) -> Path:
        """A run folder; ``training`` (``<budget>__seed<k>``) only for a learned agent."""
        name = f"{agent.replace(':', '_')}__{env_id.replace('/', '_')}__{track}__{schedule}"
        return self.runs / (f"{name}__{training}" if training else name)


def check_writable_dir(path: str | os.PathLike, what: str) -> Path:
    """``path`` as a folder that can be created and written, or ValueError saying why not
    (checked before any work, so a long run never fails at its last write).

    Example:
        >>> import tempfile
        >>> f = Path(tempfile.mkdtemp()) / "file"; _ = f.write_text("x")
        >>> check_writable_dir(f / "run", "--out")
        Traceback (most recent call last):
        ...
        ValueError: --out: .../file is a file, not a folder; give a folder path
    """
    path = Path(path)
    for p in (path, *path.parents):
        if p.exists():
            if not p.is_dir():
                raise ValueError(f"{what}: {p} is a file, not a folder; give a folder path")
            if not os.access(p, os.W_OK | os.X_OK):
                raise ValueError(f"{what}: {p} is not writable")
            break
    # access() does not know every file system (/proc, read-only mounts): make the missing
    # folders, then take away what was made, so the check leaves nothing behind
    missing = [p for p in (path, *path.parents) if not p.exists()][::-1]
    made = []
    try:
        for p in missing:
            p.mkdir()
            made.append(p)
    except OSError as exc:
        raise ValueError(f"{what}: cannot create the folder {path} ({exc.strerror or exc})") from exc
    finally:
        for p in reversed(made):
            with contextlib.suppress(OSError):
                p.rmdir()
    return path
