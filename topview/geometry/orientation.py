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


def orientations(track_id: np.ndarray, centres: np.ndarray, boxes: np.ndarray, vp_x: float, width: float,
                 centre_tol_px: float = 1.0, straight_tol_px: float = 0.5, block: int = 4_000_000) -> np.ndarray:
    """:func:`orientation` for every observation at once: ``track_id`` (N,), ``centres`` (N, 2) the box centres
    in trajectory order within each track, ``boxes`` (N, 4) x1, y1, x2, y2. One numpy pass per track (all its
    boxes against all its trajectory segments, ``block`` pairs at a time), the same answers as the per-box loop."""
    out = np.full(len(track_id), SIDE_VIEW, dtype=object)
    offset = abs(vp_x - width / 2)
    x1, y1, x2 = boxes[:, 0], boxes[:, 1], boxes[:, 2]
    ref = (x1 + x2) / 2 - (0.0 if offset <= centre_tol_px else offset)
    order = np.argsort(track_id, kind="stable")
    starts = np.flatnonzero(np.r_[True, track_id[order][1:] != track_id[order][:-1]])
    for idx in np.split(order, starts[1:]):
        if len(idx) < 2:
            continue
        a, b = centres[idx[:-1]], centres[idx[1:]]
        dy = b[:, 1] - a[:, 1]
        step = max(1, block // len(a))
        for lo in range(0, len(idx), step):
            j = idx[lo:lo + step]
            with np.errstate(divide="ignore", invalid="ignore"):
                t = (y1[j, None] - a[None, :, 1]) / dy[None]
                qx = a[None, :, 0] + t * (b[None, :, 0] - a[None, :, 0])
            hit = (dy[None] != 0) & (t >= 0) & (t <= 1) & (qx >= x1[j, None]) & (qx <= x2[j, None])
            any_hit = hit.any(1)
            last = hit.shape[1] - 1 - hit[:, ::-1].argmax(1)  # "the last intersection wins"
            q = qx[np.arange(len(j)), last]
            label = np.where(q < ref[j] - straight_tol_px, TURNING_LEFT,
                             np.where(q > ref[j] + straight_tol_px, TURNING_RIGHT, MOVING_STRAIGHT))
            out[j[any_hit]] = label[any_hit]
    return out
