"""BEV frame (origin under the camera, +y along its ground-projected view, +x to its right) -> national grid.

pyproj's WGS84 -> EPSG:27700 here is a Helmert transform (no grid download): metre-level absolute accuracy,
exact relative geometry.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

BNG = "EPSG:27700"
WGS84 = "EPSG:4326"


@lru_cache(maxsize=4)
def _transformer(src: str, dst: str):
    from pyproj import Transformer

    return Transformer.from_crs(src, dst, always_xy=True)


def lonlat_to_bng(lon, lat) -> tuple[np.ndarray, np.ndarray]:
    return _transformer(WGS84, BNG).transform(np.asarray(lon, float), np.asarray(lat, float))


def bng_to_lonlat(easting, northing) -> tuple[np.ndarray, np.ndarray]:
    return _transformer(BNG, WGS84).transform(np.asarray(easting, float), np.asarray(northing, float))


def checked_crs(crs: str):
    """The pyproj CRS of a user's ground coordinates, checked: a projected CRS in metres or a geographic one
    (lon, lat); a ValueError that says which otherwise."""
    from pyproj import CRS
    from pyproj.exceptions import CRSError

    try:
        c = CRS.from_user_input(crs)
    except CRSError as err:
        raise ValueError(f"unknown CRS {crs!r} ({err})") from err
    if c.is_projected:
        unit = c.axis_info[0].unit_name if c.axis_info else ""
        if unit not in ("metre", "meter"):
            raise ValueError(f"CRS {crs!r} is projected in {unit or 'unknown units'}, not metres")
    elif not c.is_geographic:
        raise ValueError(f"CRS {crs!r} is neither projected (metres) nor geographic (lon, lat)")
    return c


def crs_to_bng(x, y, crs: str) -> tuple[np.ndarray, np.ndarray]:
    """Easting/northing of points given in ``crs`` (x, y in the CRS's own order: lon, lat for a geographic one)."""
    c = checked_crs(crs)
    x, y = np.asarray(x, float), np.asarray(y, float)
    if c.equals(BNG):
        return x, y
    return _transformer(c.to_wkt(), BNG).transform(x, y)


def bev_to_bng(x_m, y_m, camera_lon: float, camera_lat: float, heading_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """Easting/northing of BEV points; ``heading_deg`` is the view direction clockwise from grid north.

    (The ~1-2 degree difference between grid north and true north in London is below what a JamCam heading
    estimate resolves; it is ignored.)
    """
    e0, n0 = lonlat_to_bng(camera_lon, camera_lat)
    h = np.radians(heading_deg)
    x, y = np.asarray(x_m, float), np.asarray(y_m, float)
    return e0 + x * np.cos(h) + y * np.sin(h), n0 - x * np.sin(h) + y * np.cos(h)


def map_pose(easting: float, northing: float, heading_deg: float) -> list[float]:
    """[lon, lat, heading] of a BEV frame whose origin is at (``easting``, ``northing``) and whose +y has grid
    bearing ``heading_deg``: the pose :func:`bev_to_bng` places it on the map with."""
    lon, lat = bng_to_lonlat(easting, northing)
    return [float(lon), float(lat), float(heading_deg % 360)]
