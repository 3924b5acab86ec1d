"""Do two clips show the same view? A PTZ JamCam is turned and zoomed between clips, and a camera model (or a
VP pooled over trajectories) of one view is wrong for another.

The signature is the blurred log-gradient of the clip's median background (moving traffic and the changing time
overlay average out); the similarity is their normalised correlation. Measured on the 12 JamCam clips here:
the two halves of one clip score 0.68-0.99 (median 0.92), clips of different cameras at most 0.50 (median 0.26).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

SAME_VIEW_MIN = 0.6
_SIZE = (176, 144)


def view_signature(frames_bgr: list[np.ndarray]) -> np.ndarray:
    """Unit-norm, zero-mean signature of a view from a few frames spread over a clip."""
    background = np.median(np.stack(frames_bgr), axis=0).astype(np.uint8)
    gray = cv2.cvtColor(background, cv2.COLOR_BGR2GRAY) if background.ndim == 3 else background
    g = cv2.resize(gray.astype(np.float32), _SIZE, interpolation=cv2.INTER_AREA)
    mag = np.log1p(np.hypot(cv2.Sobel(g, cv2.CV_32F, 1, 0), cv2.Sobel(g, cv2.CV_32F, 0, 1)))
    mag = cv2.GaussianBlur(mag, (0, 0), 2)
    mag -= mag.mean()
    return mag / max(float(np.linalg.norm(mag)), 1e-9)


def clip_signature(path: Path | str, samples: int = 10) -> np.ndarray:
    """:func:`view_signature` of ``samples`` frames evenly spread over the clip."""
    from topview.io.video import ClipReader

    with ClipReader(path) as reader:
        frames = [f.image_bgr for f in reader.frames(strict=False)]
    step = max(1, len(frames) // samples)
    return view_signature(frames[::step])


def view_similarity(a: np.ndarray, b: np.ndarray) -> float:
    return float((a * b).sum())
