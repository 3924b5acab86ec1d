"""The ground a camera sees: the image (below the horizon) mapped to the BEV, cut at a usable range.

Occupancy cells outside it are never observed, so counting them as empty would be wrong; GIS users also want to see
each camera's footprint on the map.
"""

from __future__ import annotations

import numpy as np

#: beyond this, boxes are a few pixels tall and BEV positions are metres off: not analysed
DEFAULT_RANGE_M = 80.0
#: nor where a ground point moves more than this (m) when its image point moves one pixel down: a box bottom
#: jitters by a pixel or so, a few m/s over the speed's one-second window here (synthetic scenes at 40-80 m: 95th
#: percentile 1.7 m/s). Toward the horizon the ground moves with the square of the range (real JamCam 07450 and
#: 08926: cars 300 m to 4 km away read 130-10,000 m/s; with 4 m per pixel still 30-65 m/s)
MAX_GROUND_M_PER_PX = 2.0


def ground_m_per_px(to_ground, px: np.ndarray, ground: np.ndarray | None = None) -> np.ndarray:
    """How far (m) the ground point of each image point (N, 2) moves when the point moves one pixel down: the
    precision of a BEV position, which falls with the square of the range toward the horizon (NaN above it).
    ``to_ground``: pixels -> BEV metres; ``ground``: the points' own ground positions, when already known."""
    px = np.asarray(px, float).reshape(-1, 2)
    ground = np.asarray(to_ground(px), float) if ground is None else ground
    step = np.asarray(to_ground(px + [0.0, 1.0]), float) - ground
    with np.errstate(invalid="ignore"):
        return np.hypot(step[:, 0], step[:, 1])


def scale_m_per_px(camera, width: int, height: int) -> dict:
    """The BEV's metric scale where a user reads it: ground metres per image pixel (one pixel down the image,
    :func:`ground_m_per_px`) at the bottom centre of the frame and at its centre (None above the horizon).
    ``camera``: anything with ``to_ground`` in metres (not the paper's BEV units)."""
    px = np.array([[width / 2, height - 1.5], [width / 2, height / 2]])
    m = ground_m_per_px(camera.to_ground, px)
    return {"bottom_centre": float(m[0]) if np.isfinite(m[0]) else None,
            "centre": float(m[1]) if np.isfinite(m[1]) else None}


def visible_ground_polygon(camera, width: int, height: int, max_range_m: float = DEFAULT_RANGE_M,
                           samples: int = 48, max_m_per_px: float = MAX_GROUND_M_PER_PX) -> np.ndarray:
    """BEV polygon (K, 2) metres, counter-clockwise, of the ground seen in the image, within ``max_range_m`` and
    where a pixel is at most ``max_m_per_px`` of ground (:func:`ground_m_per_px`: the analytics leave coarser
    positions out, so their cells are not observed either).

    ``camera`` is anything with ``to_ground(px (N, 2)) -> (N, 2)`` (NaN/inf above the horizon). A homography of a
    rectangle below the horizon is convex, so the polygon is the convex hull of a dense grid of mapped pixels,
    clipped to the range disk. Returns an empty array when no pixel maps to usable ground.
    """
    from scipy.spatial import ConvexHull
    from shapely import Point, Polygon
    from shapely.geometry.polygon import orient

    if getattr(camera, "ground_frame", None) is not None:  # a surveyed camera: its own BEV, as its road users'
        import dataclasses

        camera = dataclasses.replace(camera, ground_frame=None)
    u, v = np.meshgrid(np.linspace(0, width, samples), np.linspace(0, height, samples))
    px = np.column_stack([u.ravel(), v.ravel()])
    ground = np.asarray(camera.to_ground(px), float)
    ok = np.isfinite(ground).all(1) & (ground_m_per_px(camera.to_ground, px, ground) <= max_m_per_px)
    ground = ground[ok]
    # a bare surveyed homography's frame is the survey's: it has no camera to be in front of or in range of (its
    # horizon is already cut, and the precision limit keeps the rows just below it out)
    under_camera = getattr(camera, "camera", None) is not None
    if under_camera:  # rows just below the horizon map very far (and their sign is unstable): those in front, in range
        ground = ground[(ground[:, 1] > 0) & (np.hypot(ground[:, 0], ground[:, 1]) <= 4 * max_range_m)]
    if len(ground) < 3:
        return np.zeros((0, 2))
    try:
        hull = ground[ConvexHull(ground).vertices]
    except Exception:  # noqa: BLE001 - degenerate (collinear) samples: no area
        return np.zeros((0, 2))
    area = Polygon(hull).intersection(Point(0, 0).buffer(max_range_m, 64)) if under_camera else Polygon(hull)
    if area.is_empty or area.geom_type != "Polygon":
        return np.zeros((0, 2))
    return np.asarray(orient(area, 1.0).exterior.coords)[:-1]
