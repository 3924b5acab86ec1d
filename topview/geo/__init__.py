"""Georeferencing: BEV metres <-> British National Grid (EPSG:27700) <-> WGS84, with pyproj."""

from topview.geo.transform import bev_to_bng, bng_to_lonlat, lonlat_to_bng

__all__ = ["bev_to_bng", "bng_to_lonlat", "lonlat_to_bng"]
