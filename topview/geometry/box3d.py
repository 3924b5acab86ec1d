"""Fit class-sized 3D boxes inside 2D boxes, for all observations at once (batched Gauss-Newton).

A road user of known size (length, width, height), heading along its track (or the road when it stands still),
stands on the ground at (X, Y). Its projected 3D box must fill its 2D box: we solve for (X, Y) and, when the
camera's scale is unknown, for the scale too (a unit-height camera sees an object of size S at distance D exactly
as a camera at height h sees one of size h*S at h*D), which calibrates the camera height from vehicle sizes.
"""

from __future__ import annotations

import numpy as np

#: typical (length, width, height) in metres per class; a fleet's own means go in the manifest's
#: ``geometry.class_sizes_m`` (cars differ by region: KITTI's, in Karlsruhe, average 3.88 x 1.63 x 1.53 m)
CLASS_SIZE_M = {"car": (4.5, 1.8, 1.5), "truck": (8.0, 2.5, 3.3), "bus": (11.0, 2.55, 4.2),
                "motorcycle": (2.1, 0.8, 1.5), "bicycle": (1.8, 0.6, 1.7), "person": (0.3, 0.5, 1.7)}


def class_sizes(classes, overrides: dict | None = None) -> np.ndarray:
    """(N, 3) length, width, height (m) of each class name: ``overrides`` over :data:`CLASS_SIZE_M`; a class
    with no size of its own takes the car's."""
    table = {**CLASS_SIZE_M, **(overrides or {})}
    return np.array([table.get(c, table["car"]) for c in classes], float).reshape(-1, 3)


#: corner order: bottom front-left, front-right, rear-right, rear-left, then the top face alike
_SIGNS = np.array([[1, -1], [1, 1], [-1, 1], [-1, -1]], float)  # (forward, right) half-size multipliers


def box_corners_world(xy: np.ndarray, heading: np.ndarray, size: np.ndarray) -> np.ndarray:
    """(N, 8, 3) corners; heading in rad, 0 = +Y (the view direction), positive toward +X."""
    fwd = np.stack([np.sin(heading), np.cos(heading)], -1)  # (N, 2)
    right = np.stack([np.cos(heading), -np.sin(heading)], -1)
    half_l, half_w = size[:, 0:1] / 2, size[:, 1:2] / 2
    ground = (xy[:, None, :] + _SIGNS[None, :, 0:1] * half_l[:, None] * fwd[:, None]
              + _SIGNS[None, :, 1:2] * half_w[:, None] * right[:, None])  # (N, 4, 2)
    bottom = np.concatenate([ground, np.zeros(ground.shape[:2] + (1,))], -1)
    top = np.concatenate([ground, np.broadcast_to(size[:, None, 2:3], ground.shape[:2] + (1,))], -1)
    return np.concatenate([bottom, top], 1)


def project_corners(P: np.ndarray, corners: np.ndarray) -> np.ndarray:
    h = np.concatenate([corners, np.ones(corners.shape[:-1] + (1,))], -1) @ P.T
    return h[..., :2] / np.where(np.abs(h[..., 2:3]) < 1e-9, 1e-9, h[..., 2:3])


def _bbox(px: np.ndarray) -> np.ndarray:
    return np.concatenate([px.min(1), px.max(1)], -1)  # (N, 4)


#: residual weights for the box sides x1, y1, x2, y2: real vehicles are not cuboids at the top (rounded, tapered
#: cabins), so the top edge counts less than the ground-contact bottom and the sides
SIDE_WEIGHTS = np.array([1.0, 0.3, 1.0, 1.0])


#: the range a fitted scale is held in; a fit that ends at either end has not converged (for a unit-height camera,
#: 0.025 is a 40 m camera, beyond the 30 m a calibration accepts; at 0.05, 20 m, ETH's 26 m camera could not be
#: fitted, and before fits started at the box's own size, camera 07450's fisheye view's vehicles ran to the bound)
SCALE_RANGE = (0.025, 20.0)


def _initial_scale(P: np.ndarray, xyxy: np.ndarray, heading: np.ndarray, size: np.ndarray,
                   xy0: np.ndarray) -> np.ndarray:
    """The scale at which the class-sized box standing at ``xy0`` is as tall in the image as the 2D box: where
    Gauss-Newton starts. From 1 (a unit-height camera's true size) it can run off where the truth is far from it:
    ETH's plaza seen 68 deg down from 26 m (k about 0.05) under a focal length 1.2x its own went to the scale's
    bound and the one person there was lost. A small object's image grows as its size for a fixed ground point, so
    the box is measured at a small scale, well below the camera (at 1 a person reaches above a unit-height one)."""
    small = 0.01
    tall = np.ptp(project_corners(P, box_corners_world(xy0, heading, size * small))[..., 1], axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        k = small * (xyxy[:, 3] - xyxy[:, 1]) / tall
    return np.clip(np.where(np.isfinite(k) & (k > 0), k, 1.0), *SCALE_RANGE)


def fit_boxes(P: np.ndarray, xyxy: np.ndarray, heading: np.ndarray, size: np.ndarray, xy0: np.ndarray,
              fit_scale: bool, iterations: int = 12, cut: np.ndarray | None = None,
              start_scale: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Batched Gauss-Newton: ground (X, Y) and optionally a scale ``k`` on the size, so that the projected 3D box's
    bounds match ``xyxy``. ``cut`` (N, 4) bool: sides (x1, y1, x2, y2) cut by the frame's edge, which bound the
    object only one way (its projection reaches at least that far out): they count only when the fit falls
    inside them. ``start_scale``: where each scale starts (default: the box's own size, :func:`_initial_scale`).
    Returns xy (N, 2), k (N,), residual rms (px)."""
    n = len(xyxy)
    params = np.column_stack([xy0, np.ones(n)])
    m = 3 if fit_scale else 2
    if fit_scale:
        params[:, 2] = _initial_scale(P, xyxy, heading, size, xy0) if start_scale is None else start_scale
    outward = np.array([-1.0, -1.0, 1.0, 1.0])  # the direction each side leaves the frame in

    def residual(p):
        corners = box_corners_world(p[:, :2], heading, size * p[:, 2:3])
        r = _bbox(project_corners(P, corners)) - xyxy
        if cut is not None:
            r = np.where(cut & (r * outward > 0), 0.0, r)  # past a cut side, as it should be: no residual
        return r * SIDE_WEIGHTS

    for _ in range(iterations):
        r = residual(params)
        J = np.empty((n, 4, m))
        for j in range(m):
            step = np.zeros_like(params)
            step[:, j] = 1e-4 * np.maximum(np.abs(params[:, j]), 1e-2)
            J[:, :, j] = (residual(params + step) - r) / step[:, j:j + 1]
        # a 3D box reaching the camera's plane projects to huge (or non-finite) bounds: its normal equations are
        # numerically singular (seen: entries of 1e23); then the batch takes a pseudo-inverse (17x slower), which
        # leaves that box to the rms check
        J, r = np.nan_to_num(J, nan=0.0, posinf=0.0, neginf=0.0), np.nan_to_num(r, nan=0.0, posinf=0.0, neginf=0.0)
        JtJ = np.einsum("nij,nik->njk", J, J) + 1e-6 * np.eye(m)
        g = -np.einsum("nij,ni->nj", J, r)[..., None]
        try:
            delta = np.linalg.solve(JtJ, g)[..., 0]
        except np.linalg.LinAlgError:
            delta = (np.linalg.pinv(JtJ) @ g)[..., 0]
        params[:, :m] += np.clip(delta, -5, 5)
        params[:, 2] = np.clip(params[:, 2], *SCALE_RANGE)
    rms = np.sqrt((residual(params) ** 2).mean(1))
    return params[:, :2], params[:, 2], rms
