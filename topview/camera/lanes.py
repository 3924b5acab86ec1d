"""Lane-marking evidence for the metric scale: lateral ground offsets of the line segments through the road VP."""

from __future__ import annotations

import numpy as np

from topview.camera.pinhole import PinholeCamera
from topview.vp.lines import angular_residual, detect_segments


def lane_marking_offsets(image_bgr: np.ndarray, unit_cam: PinholeCamera, vp, road_yaw_deg: float,
                         mask: np.ndarray | None = None, threshold_deg: float = 0.7, lens=None,
                         segments: np.ndarray | None = None) -> np.ndarray:
    """Lateral positions (unit-height camera) of the painted lines converging on the road VP, one per marking.

    Segments through the VP in the lower half of the image are back-projected to the ground; their offsets across
    the road are clustered so that the two edges of one painted line count once. ``lens``: the camera and the VP
    are on this lens' undistorted canvas (see :func:`~topview.vp.lines.detect_segments`). ``segments``: that
    function's segments of this image, where the caller has them already (they do not depend on the camera).
    """
    h = image_bgr.shape[0] if lens is None else lens.canvas_size[1]
    seg = detect_segments(image_bgr, mask, lens=lens) if segments is None else segments
    if not len(seg):
        return np.zeros(0)
    seg = seg[(seg[:, 1] + seg[:, 3]) / 2 > h * 0.45]
    res = angular_residual(seg, np.array([[vp[0], vp[1], 1.0]]))[0]
    seg = seg[res < np.radians(threshold_deg)]
    if len(seg) < 2:
        return np.zeros(0)
    mid = (seg[:, :2] + seg[:, 2:]) / 2
    ground = unit_cam.ground_from_image(mid)
    ok = np.isfinite(ground).all(1)
    yaw = np.radians(road_yaw_deg)
    across = np.array([np.cos(yaw), -np.sin(yaw)])  # unit vector across the road on the ground
    offsets = np.sort(ground[ok] @ across)
    if len(offsets) < 2:
        return offsets
    # merge the two edges of a painted line (and repeated dashes) into one marking
    span = offsets[-1] - offsets[0]
    breaks = np.flatnonzero(np.diff(offsets) > 0.04 * span) + 1
    return np.array([c.mean() for c in np.split(offsets, breaks)])
