"""The ground a camera sees: the image (below the horizon) mapped to the BEV, cut at a usable range.

Occupancy cells outside it are never observed, so counting them as empty would be wrong; GIS users also want to see
each camera's footprint on the map.
"""

from __future__ import annotations

import numpy as np

#: beyond this, boxes are a few pixels tall and BEV positions are metres off: not analysed
DEFAULT_RANGE_M = 80.0


def visible_ground_polygon(camera, width: int, height: int, max_range_m: float = DEFAULT_RANGE_M,
                           samples: int = 48) -> np.ndarray:
    """BEV polygon (K, 2) metres, counter-clockwise, of the ground seen in the image and within ``max_range_m``.

    ``camera`` is anything with ``to_ground(px (N, 2)) -> (N, 2)`` (NaN/inf above the horizon). A homography of a
    rectangle below the horizon is convex, so the polygon is the convex hull of a dense grid of mapped pixels,
    clipped to the range disk. Returns an empty array when no pixel maps to usable ground.
    """
    from scipy.spatial import ConvexHull
    from shapely import Point, Polygon

    u, v = np.meshgrid(np.linspace(0, width, samples), np.linspace(0, height, samples))
    ground = np.asarray(camera.to_ground(np.column_stack([u.ravel(), v.ravel()])), float)
    ok = np.isfinite(ground).all(1)
    ground = ground[ok]
    # rows just below the horizon map very far (and their sign is unstable): keep those in front, in range
    ground = ground[(ground[:, 1] > 0) & (np.hypot(ground[:, 0], ground[:, 1]) <= 4 * max_range_m)]
    if len(ground) < 3:
        return np.zeros((0, 2))
    try:
        hull = ground[ConvexHull(ground).vertices]
    except Exception:  # noqa: BLE001 - degenerate (collinear) samples: no area
        return np.zeros((0, 2))
    area = Polygon(hull).intersection(Point(0, 0).buffer(max_range_m, 64))
    if area.is_empty or area.geom_type != "Polygon":
        return np.zeros((0, 2))
    return np.asarray(area.exterior.coords)[:-1]
