"""Rollout videos (``tfp-bench eval --video N``): the env's rendered front view at every
control step, as an H.264 mp4 through imageio's ffmpeg plugin, with the query instants
and the outcome drawn on.

Overlays: the frame of each query gets a yellow border (the executor re-queried there)
and every frame the running caption ``query k  dt 0.35 s`` of the last query; the last
frame is held for one second with the outcome (``success``, or ``failure: <tag>``) on a
green or red band. Files go to ``<run>/videos/<seed>.mp4``, written atomically.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

VIDEO_DIR = "videos"
FPS = 20
SCALE = 2  # frames are upscaled (nearest) so that 64 and 128 px renders are legible
QUERY_COLOUR = (255, 210, 0)
OK_COLOUR, FAIL_COLOUR = (40, 170, 60), (200, 40, 40)


def video_path(run_dir: str | Path, seed: int) -> Path:
    return Path(run_dir) / VIDEO_DIR / f"{int(seed)}.mp4"


def has_video(run_dir: str | Path, seed: int) -> bool:
    return video_path(run_dir, seed).is_file()


def outcome_text(record: dict[str, Any]) -> str:
    """``success`` or ``failure: <tag>`` (``failure`` without a tag)."""
    if record.get("success"):
        return "success"
    tag = record.get("failure_tag")
    return f"failure: {tag}" if tag else "failure"


def annotate(frames: list[np.ndarray], schedule: list[tuple[int, float]], record: dict[str, Any],
             fps: int = FPS) -> list[np.ndarray]:
    """The video's frames: ``frames`` (the start, then one per control step; each (h, w, 3)
    uint8) upscaled with the overlays of the module doc. ``schedule`` is the executor's
    (E, dt) per query."""
    from PIL import Image, ImageDraw

    if not frames:
        raise ValueError("no frames to write: the episode was not filmed (ChunkExecutor.film)")
    query_at: dict[int, tuple[int, float]] = {}
    step = 0
    for q, (e, _) in enumerate(schedule):
        # the dt a query reports is the length of the chunk before it
        query_at[step] = (q, schedule[q - 1][1] if q else float("nan"))
        step += e
    out, caption = [], ""
    for i, frame in enumerate(frames):
        arr = np.asarray(frame, dtype=np.uint8)
        if arr.ndim != 3 or arr.shape[2] != 3:
            raise ValueError(f"frame {i} must be (h, w, 3) RGB, got shape {arr.shape}")
        img = Image.fromarray(arr).resize((arr.shape[1] * SCALE, arr.shape[0] * SCALE), Image.NEAREST)
        draw = ImageDraw.Draw(img)
        if i in query_at:
            q, dt = query_at[i]
            caption = f"query {q}" + ("" if q == 0 else f"  dt {dt:.2f} s")
            draw.rectangle([0, 0, img.width - 1, img.height - 1], outline=QUERY_COLOUR, width=3)
        draw.text((4, 2), caption, fill=(255, 255, 255))
        out.append(np.asarray(img))
    last = Image.fromarray(out[-1].copy())
    draw = ImageDraw.Draw(last)
    text = outcome_text(record)
    draw.rectangle([0, last.height - 16, last.width, last.height], fill=OK_COLOUR if record.get("success") else FAIL_COLOUR)
    draw.text((4, last.height - 14), text, fill=(255, 255, 255))
    out.extend([np.asarray(last)] * fps)
    return out


def write_video(run_dir: str | Path, seed: int, frames: list[np.ndarray], schedule: list[tuple[int, float]],
                record: dict[str, Any], fps: int = FPS) -> Path:
    """Write ``<run>/videos/<seed>.mp4`` atomically; returns its path."""
    import imageio.v2 as imageio

    path = video_path(run_dir, seed)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp{os.getpid()}.mp4")
    annotated = annotate(frames, schedule, record, fps)
    h, w = annotated[0].shape[:2]
    if h % 2 or w % 2:  # H.264 with yuv420p needs even sides
        annotated = [a[: h - h % 2, : w - w % 2] for a in annotated]
    with imageio.get_writer(tmp, fps=fps, codec="libx264", quality=7, macro_block_size=1,
                            ffmpeg_log_level="error") as writer:
        for a in annotated:
            writer.append_data(a)
    os.replace(tmp, path)
    return path
