"""mp4 videos of evaluation episodes, written with OpenCV's bundled FFmpeg (no extra dependency)."""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np


def write_video(path: str, frames: Sequence[np.ndarray], *, fps: int = 30) -> str:
    """Write RGB frames ``(H, W, 3)`` (or grey ``(H, W)``) uint8 to an mp4 file; returns the path."""
    try:
        import cv2
    except ImportError as exc:  # pragma: no cover - opencv ships with the dmc/atari extras
        raise ImportError("videos need OpenCV: pip install 'otil[dmc]' (opencv-python-headless)") from exc
    if len(frames) == 0:
        raise ValueError("no frames to write")
    first = np.asarray(frames[0])
    if first.dtype != np.uint8 or first.ndim not in (2, 3):
        raise ValueError(f"frames must be uint8 (H, W, 3) or (H, W), got {first.dtype} {first.shape}")
    h, w = first.shape[:2]
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    tmp = f"{path}.tmp.mp4"
    writer = cv2.VideoWriter(tmp, cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
    if not writer.isOpened():  # pragma: no cover - an OpenCV build without FFmpeg
        raise RuntimeError("OpenCV cannot write mp4 here (built without FFmpeg)")
    for f in frames:
        f = np.asarray(f)
        writer.write(cv2.cvtColor(f, cv2.COLOR_GRAY2BGR) if f.ndim == 2 else cv2.cvtColor(f, cv2.COLOR_RGB2BGR))
    writer.release()
    os.replace(tmp, path)
    return path
