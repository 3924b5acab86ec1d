"""GeoPackage writer: one file per camera-day and one for the city, every layer in EPSG:27700.

Written through pyogrio (GDAL), to a temporary name first, so a killed run never leaves half a file behind.
Layer and field meanings are in docs/outputs.md ("The day's GeoPackages"); the attribution is stored in the dataset's
metadata (``gpkg_metadata``), in each layer's description and in the ``cameras`` layer's ``attribution`` field.
"""

from __future__ import annotations

from pathlib import Path

import geopandas as gpd
import pandas as pd
import pyogrio

from topview.outputs.atomic import atomic_path

ATTRIBUTION = "Powered by TfL Open Data"
#: layer name -> (geometry type, one-line description); the order is the order in the file
LAYERS = {
    "cameras": ("Point", "one row per camera: location, heading, what was observed and how many contacts"),
    "camera_areas": ("Polygon", "the ground each camera sees and that was analysed (visible area within range)"),
    "observations": ("Point", "one row per track per instant: class, position, speed, stationary, 3D box size"),
    "tracks": ("LineString", "one row per cleaned track: path, class, first/last time, length, mean speed"),
    "occupancy": ("Polygon", "grid cells: observations, dwell seconds and distinct tracks per class and state"),
    "proximity_events": ("Point", "contact events: a pair closer than the threshold, start, end, minimum distance"),
    "camera_hourly": ("Point", "per camera and UTC hour: pair-instants, contact events, people exposed/observed"),
}


def _prepare(gdf: gpd.GeoDataFrame) -> gpd.GeoDataFrame:
    """GPKG field types: object columns of mixed/None become strings, bools stay, datetimes keep UTC."""
    out = gdf.copy()
    for col in out.columns:
        if col == out.geometry.name:
            continue
        if out[col].dtype == object or str(out[col].dtype).startswith("string") or str(out[col].dtype) == "str":
            out[col] = out[col].astype(object).where(out[col].notna(), None)
            out[col] = out[col].map(lambda v: v if v is None or isinstance(v, str) else str(v))
    return out


def write_geopackage(path: Path | str, layers: dict[str, gpd.GeoDataFrame], metadata: dict | None = None) -> Path:
    """Write ``layers`` (name -> GeoDataFrame in EPSG:27700) to ``path``; missing layers are written empty."""
    path = Path(path)
    meta = {"attribution": ATTRIBUTION, "generator": "topview", **(metadata or {})}
    meta = {k: str(v) for k, v in meta.items()}
    with atomic_path(path) as tmp:
        for i, (name, (geom_type, description)) in enumerate(LAYERS.items()):
            gdf = layers.get(name)
            if gdf is None:
                gdf = gpd.GeoDataFrame({"camera_id": pd.Series(dtype=str)}, geometry=gpd.GeoSeries([], crs="EPSG:27700"))
            if gdf.crs is None or gdf.crs.to_epsg() != 27700:
                raise ValueError(f"layer {name} must be in EPSG:27700, not {gdf.crs}")
            pyogrio.write_dataframe(
                _prepare(gdf), tmp, layer=name, driver="GPKG", geometry_type=geom_type, append=False,
                dataset_metadata=meta if i == 0 else None,
                layer_metadata={"DESCRIPTION": f"{description}. {ATTRIBUTION}."},
                layer_options={"DESCRIPTION": f"{description}. {ATTRIBUTION}.", "IDENTIFIER": name})
    return path


def merge_layers(parts: list[dict[str, gpd.GeoDataFrame]]) -> dict[str, gpd.GeoDataFrame]:
    """Concatenate the same layers of several camera-days (the city-wide file)."""
    merged = {}
    for name in LAYERS:
        frames = [p[name] for p in parts if name in p and len(p[name])]
        if frames:
            merged[name] = gpd.GeoDataFrame(pd.concat(frames, ignore_index=True), crs="EPSG:27700")
    return merged
