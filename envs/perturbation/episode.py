"""One episode's perturbation: its drawn parameters, and the parts an env applies itself
(the instruction's paraphrase, the static camera's per-frame noise)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from .language import paraphrase
from .noise import corrupt
from .spec import Perturbation, dimension_index, draw


class EpisodePerturbation:
    """The perturbation of the episode a reset started (``dim`` None: none).

    ``params`` holds what was drawn and applied (JSON-ready), reported as
    ``info["perturbation"]`` on reset; envs add what they wrote with ``record``.
    """

    def __init__(self, perturbation: Perturbation | None, params: dict[str, Any]) -> None:
        self.perturbation = perturbation
        self.params = params
        self._frames = (np.random.default_rng(params["frame_seed"]) if perturbation is not None
                        and perturbation.dim == "noise" else None)

    @classmethod
    def none(cls) -> EpisodePerturbation:
        return cls(None, {})

    @classmethod
    def draw(cls, perturbation: Perturbation | None, seed: int | None, n_joints: int = 0,
             layout_kinds: tuple[str, ...] = ("shift",), np_random: np.random.Generator | None = None
             ) -> EpisodePerturbation:
        """The episode's parameters, drawn from seed ``seed``'s perturbation stream; for an
        unseeded reset (``seed`` None) from the env's own generator ``np_random`` (so that
        ``reset(seed=s); reset()`` is reproducible, as Gymnasium requires; fresh entropy
        only without one); ``layout_kinds``: the layout kinds the env applies
        (``spec.LAYOUT_KINDS``)."""
        if perturbation is None:
            return cls.none()
        if seed is not None:
            rng = perturbation.rng(seed)
        elif np_random is not None:
            rng = np.random.default_rng(np_random.integers(2**63))
        else:
            rng = np.random.default_rng()
        return cls(perturbation, draw(perturbation, rng, n_joints=n_joints, layout_kinds=layout_kinds))

    @property
    def dim(self) -> str | None:
        return None if self.perturbation is None else self.perturbation.dim

    def record(self, applied: dict[str, Any]) -> None:
        """Add what the env applied (a pose, colours) to ``params``."""
        self.params.update(applied)

    def robot_start(self, q0: np.ndarray, feasible: Callable[[np.ndarray], bool]) -> np.ndarray:
        """The robot dimension's start joints: ``q0`` offset by the drawn radius along the
        drawn direction, else the other way, then half as far (six halvings), the first
        that ``feasible`` accepts (``q0`` when none does); the applied norm is recorded."""
        r, u = self.params["magnitude"], np.asarray(self.params["direction"])
        q = q0
        for k in range(12):
            cand = q0 + (r / 2 ** (k // 2)) * u * (1 if k % 2 == 0 else -1)
            if feasible(cand):
                q = cand
                break
        self.record({"applied_rad": float(np.linalg.norm(q - q0))})
        return q

    def instruction(self, text: str) -> str:
        """The episode's instruction: the task's own, paraphrased under ``language``."""
        if self.dim != "language":
            return text
        out, edits = paraphrase(text, int(self.params["magnitude"]), np.random.default_rng(self.params["edit_seed"]))
        self.record({"instruction": out, "edits": edits})
        return out

    def corrupt(self, image: np.ndarray) -> np.ndarray:
        """The static camera's frame (H, W, 3) uint8, corrupted under ``noise`` (a new
        draw of the episode's noise stream for every frame; fog's field is drawn once)."""
        if self._frames is None:
            return image
        p = self.params
        # fog is one field for the episode (the same draw every frame), the others per frame
        rng = np.random.default_rng(p["frame_seed"]) if p["kind"] == "fog" else self._frames
        return corrupt(image, p["kind"], p["magnitude"], p["angle_deg"], rng)

    def info(self, mode: str = "readable") -> Any:
        """``info["perturbation"]``: ``params`` (readable), or (3,) float64 [dimension index,
        level, magnitude] where info must be numeric."""
        if mode == "numeric":
            return np.array([dimension_index(self.dim), self.params["level"], self.params["magnitude"]], np.float64)
        return dict(self.params)
