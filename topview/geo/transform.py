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


@lru_cache(maxsize=1)
def bng_area_lonlat() -> tuple[float, float, float, float]:
    """(west, south, east, north) in degrees: where EPSG:27700 is defined (pyproj's area of use), so where every
    map output of topview (GeoPackage layers, eastings and northings) means anything."""
    from pyproj import CRS

    return tuple(CRS.from_user_input(BNG).area_of_use.bounds)


def off_the_grid(lon: float, lat: float) -> str | None:
    """Why a camera at (lon, lat) cannot be put on the British National Grid, or None where it can. Off the grid
    the transform still returns numbers (a London camera with lat and lon swapped lands about 9,000 km away), so
    a position is checked where it enters, with the likely mistake named: lat and lon swapped, or (0, 0) standing
    in for none."""
    if not (np.isfinite(lon) and np.isfinite(lat)):
        return f"lat {lat}, lon {lon} is not a position"
    west, south, east, north = bng_area_lonlat()

    def inside(x, y):
        return west <= x <= east and south <= y <= north

    if inside(lon, lat):
        return None
    where = (f"lat {lat:g}, lon {lon:g} lies outside the British National Grid's area "
             f"(lat {south:g} to {north:g}, lon {west:g} to {east:g}), where all of topview's map outputs are")
    if lat == 0 and lon == 0:
        return f"{where}; (0, 0) is a missing position's usual placeholder: leave lat and lon out instead"
    if inside(lat, lon):
        return f"{where}; lat and lon look swapped (lat {lon:g}, lon {lat:g} would be on it)"
    return where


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


def _crs_to(x, y, crs: str, dst: str) -> tuple[np.ndarray, np.ndarray]:
    """Points given in ``crs`` (x, y in the CRS's own order: lon, lat for a geographic one) in ``dst``."""
    c = checked_crs(crs)
    x, y = np.asarray(x, float), np.asarray(y, float)
    if c.equals(dst):
        return x, y
    return _transformer(c.to_wkt(), dst).transform(x, y)


def crs_to_bng(x, y, crs: str) -> tuple[np.ndarray, np.ndarray]:
    """Easting/northing of points given in ``crs``."""
    return _crs_to(x, y, crs, BNG)


def crs_to_lonlat(x, y, crs: str) -> tuple[np.ndarray, np.ndarray]:
    """WGS84 lon, lat of points given in ``crs``."""
    return _crs_to(x, y, crs, WGS84)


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
