"""Algorithm 1 of the TopView paper: a road user's orientation from its trajectory line, its 2D box and the VP.

Implemented as the paper writes it, including its asymmetric test in the off-centre branch (both comparisons
against ``M - |vp_x - w/2|``) and "the last intersection wins" loop; ``centre_tol_px`` is the paper's "≈ 0".
"""

from __future__ import annotations

import numpy as np

TURNING_LEFT, TURNING_RIGHT, MOVING_STRAIGHT, SIDE_VIEW = "turning left", "turning right", "moving straight", \
    "side view"


def _crossings_with_top_edge(points: np.ndarray, x1: float, x2: float, y1: float) -> np.ndarray:
    """x of every crossing of the polyline ``points`` (K, 2) with the segment y = y1, x in [x1, x2]."""
    if len(points) < 2:
        return np.zeros(0)
    a, b = points[:-1], points[1:]
    dy = b[:, 1] - a[:, 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (y1 - a[:, 1]) / dy
        qx = a[:, 0] + t * (b[:, 0] - a[:, 0])
    hit = (dy != 0) & (t >= 0) & (t <= 1) & (qx >= x1) & (qx <= x2)
    return qx[hit]


def orientation(trajectory: np.ndarray, vp_x: float, width: float, x1: float, y1: float, x2: float, y2: float,
                centre_tol_px: float = 1.0, straight_tol_px: float = 0.5) -> str:
    """Algorithm 1: ``trajectory`` is the track's line points (K, 2) in pixels; returns F."""
    F = None
    M = (x1 + x2) / 2
    offset = abs(vp_x - width / 2)
    # the paper's two branches differ only in the reference: M when the VP is at the image centre, else
    # M - |vp_x - w/2| (for a VP on either side)
    ref = M if offset <= centre_tol_px else M - offset
    for q_x in _crossings_with_top_edge(np.asarray(trajectory, float), x1, x2, y1):
        if q_x < ref - straight_tol_px:
            F = TURNING_LEFT
        elif q_x > ref + straight_tol_px:
            F = TURNING_RIGHT
        else:
            F = MOVING_STRAIGHT
    return SIDE_VIEW if F is None else F
