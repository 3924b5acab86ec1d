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
BACKGROUND_SAMPLES = 10
_SIZE = (176, 144)


def background_signature(background: np.ndarray) -> np.ndarray:
    """Unit-norm, zero-mean signature of a view from its :func:`clip_background`."""
    gray = cv2.cvtColor(background, cv2.COLOR_BGR2GRAY) if background.ndim == 3 else background
    g = cv2.resize(gray.astype(np.float32), _SIZE, interpolation=cv2.INTER_AREA)
    mag = np.log1p(np.hypot(cv2.Sobel(g, cv2.CV_32F, 1, 0), cv2.Sobel(g, cv2.CV_32F, 0, 1)))
    mag = cv2.GaussianBlur(mag, (0, 0), 2)
    mag -= mag.mean()
    return mag / max(float(np.linalg.norm(mag)), 1e-9)


def clip_background(path: Path | str, samples: int = BACKGROUND_SAMPLES) -> np.ndarray:
    """The median of ``samples`` frames evenly spread over the clip.

    The camera is calibrated on it rather than on one frame: moving road users, rain streaks, sensor grain and
    compression noise average out, so the line VPs see the scene's own edges. Measured against the first frame:
    on the 12 synthetic scenes of ``pipelines/evaluate_geometry.py`` the focal-length error went from at most
    6.3% to at most 2.8% and the median BEV error within 40 m from 0.58 to 0.44 m; on the labelled JamCam clips
    (``pipelines/evaluate_vp.py``) the road VP from 7.3 / 2.6 deg to 5.3 / 0.3 deg off the track reference.
    """
    from topview.io.video import ClipReader

    with ClipReader(path) as reader:
        step = max(1, reader.info.frame_count // samples)
        frames = [f.image_bgr for f in reader.frames(strict=False, stride=step)]  # the rest grabbed, not converted
    return np.median(np.stack(frames), axis=0).astype(np.uint8)


def view_similarity(a: np.ndarray, b: np.ndarray) -> float:
    return float((a * b).sum())


def pooling_problem(reference: np.ndarray, reference_signature: np.ndarray, image: np.ndarray,
                    kind: str) -> str | None:
    """Why ``image`` (a clip's background or a still) cannot be pooled with ``reference`` (the first input's, whose
    :func:`background_signature` the caller computed once): another frame size or another view; None where it
    can. ``kind``: "clips" or "stills", for the message."""
    if image.shape != reference.shape:
        return (f"{image.shape[1]}x{image.shape[0]} against {reference.shape[1]}x{reference.shape[0]}: pooled "
                f"{kind} must share one view")
    similarity = view_similarity(reference_signature, background_signature(image))
    if similarity < SAME_VIEW_MIN:
        return (f"another view: it does not show the view of the first (similarity {similarity:.2f} < "
                f"{SAME_VIEW_MIN}: the camera was turned or zoomed); pool only {kind} of one view")
    return None
