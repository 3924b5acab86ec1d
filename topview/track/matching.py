"""Box affinities and thresholded linear assignment."""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment


def iou_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pairwise IoU of xyxy boxes, (len(a), len(b))."""
    a = np.asarray(a, dtype=float).reshape(-1, 4)
    b = np.asarray(b, dtype=float).reshape(-1, 4)
    if not len(a) or not len(b):
        return np.zeros((len(a), len(b)))
    tl = np.maximum(a[:, None, :2], b[None, :, :2])
    br = np.minimum(a[:, None, 2:], b[None, :, 2:])
    inter = np.prod(np.clip(br - tl, 0, None), axis=2)
    area_a = np.prod(a[:, 2:] - a[:, :2], axis=1)
    area_b = np.prod(b[:, 2:] - b[:, :2], axis=1)
    return inter / np.maximum(area_a[:, None] + area_b[None, :] - inter, 1e-9)


def containment(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The share of the smaller of two xyxy boxes that lies inside the other, for boxes ``a`` and ``b`` broadcast
    against each other ((N, 4) with (N, 4) pairwise in order, ``a[:, None]`` with ``b[None]`` for all pairs): 1
    where one box holds the other, as a second, partial box on one road user does, whatever their sizes."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    inter = np.prod(np.clip(np.minimum(a[..., 2:], b[..., 2:]) - np.maximum(a[..., :2], b[..., :2]), 0, None), axis=-1)
    smaller = np.minimum(np.prod(a[..., 2:] - a[..., :2], axis=-1), np.prod(b[..., 2:] - b[..., :2], axis=-1))
    return inter / np.maximum(smaller, 1e-9)


def assign(cost: np.ndarray, max_cost: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Minimum-cost matching keeping only pairs with cost <= max_cost.

    Returns (matches (K, 2) of row/col indices, unmatched rows, unmatched cols).
    """
    rows_n, cols_n = cost.shape
    if rows_n == 0 or cols_n == 0:
        return np.zeros((0, 2), dtype=np.int64), np.arange(rows_n), np.arange(cols_n)
    big = max_cost + 1e5
    r, c = linear_sum_assignment(np.where(cost > max_cost, big, cost))
    ok = cost[r, c] <= max_cost
    matches = np.column_stack([r[ok], c[ok]]).astype(np.int64)
    return (matches, np.setdiff1d(np.arange(rows_n), matches[:, 0]),
            np.setdiff1d(np.arange(cols_n), matches[:, 1]))
