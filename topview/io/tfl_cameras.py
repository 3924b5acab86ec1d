"""Turn TfL's JamCam metadata (the /Place/Type/JamCam CSV dump and the GeoJSON) into the camera table."""

from __future__ import annotations

import ast
import csv
import json
import logging
from pathlib import Path

from topview.geo.transform import off_the_grid
from topview.io.manifest import Camera
from topview.io.video import camera_id_from_name

log = logging.getLogger(__name__)


def _camera(where: str, cam_id: str, name: str, lat: float, lon: float, view: str) -> Camera:
    """A TfL camera; one whose position cannot be on the national grid (swapped, (0, 0), abroad) is kept, with
    its name and view, but without the position, and the row is named."""
    problem = off_the_grid(lon, lat)
    if problem:
        log.warning("%s (camera %s): %s; kept without a position (BEV metres, no map positions)", where, cam_id,
                    problem)
        lat = lon = None
    return Camera(id=cam_id, name=name, lat=lat, lon=lon, view=view)


def _from_csv(path: Path) -> dict[str, Camera]:
    cameras: dict[str, Camera] = {}
    with path.open(newline="") as fh:
        for row_no, row in enumerate(csv.DictReader(fh), start=2):
            cam_id = camera_id_from_name(row.get("id", ""))
            if cam_id is None:
                log.warning("%s line %d: no JamCam id in %r, skipped", path, row_no, row.get("id"))
                continue
            try:
                props = {p["key"]: p["value"] for p in ast.literal_eval(row.get("additionalProperties") or "[]")}
                cameras[cam_id] = _camera(f"{path} line {row_no}", cam_id, row.get("commonName", ""),
                                          float(row["lat"]), float(row["lon"]), props.get("view", ""))
            except (ValueError, SyntaxError, KeyError, TypeError) as err:
                log.warning("%s line %d (camera %s): unusable row, skipped: %s", path, row_no, cam_id, err)
    return cameras


def _from_geojson(path: Path) -> dict[str, Camera]:
    cameras: dict[str, Camera] = {}
    data = json.loads(path.read_text())
    if not isinstance(data, dict):
        raise ValueError(f"not a GeoJSON FeatureCollection (its top level is a {type(data).__name__})")
    features = data.get("features", [])
    for i, feature in enumerate(features if isinstance(features, list) else []):
        props = (feature.get("properties") if isinstance(feature, dict) else None) or {}
        cam_id = camera_id_from_name(props.get("videoUrl") or props.get("imageUrl") or props.get("id") or "")
        coords = ((feature.get("geometry") if isinstance(feature, dict) else None) or {}).get("coordinates") or []
        if cam_id is None or len(coords) < 2:
            log.warning("%s feature %d: no camera id or no coordinates, skipped", path, i)
            continue
        try:
            cameras[cam_id] = _camera(f"{path} feature {i}", cam_id, props.get("commonName", ""), float(coords[1]),
                                      float(coords[0]), str(props.get("view", "")).replace("\\/", "/"))
        except (ValueError, TypeError) as err:
            log.warning("%s feature %d (camera %s): unusable, skipped: %s", path, i, cam_id, err)
    return cameras


def _read(reader, path: Path) -> dict[str, Camera]:
    """One metadata file's cameras; an unreadable file is a warning (its cameras are unknown), not a failed night."""
    try:
        return reader(path)
    except (OSError, UnicodeDecodeError, ValueError, AttributeError, csv.Error) as err:
        log.warning("%s: not readable TfL camera metadata (%s: %s); its cameras are unknown", path,
                    type(err).__name__, err)
        return {}


def load_tfl_cameras(csv_path: Path | None = None, geojson_path: Path | None = None) -> dict[str, Camera]:
    """Cameras by id. The GeoJSON (newer) gives position and view; the CSV fills names and missing cameras."""
    table: dict[str, Camera] = {}
    if csv_path is not None:
        table.update(_read(_from_csv, Path(csv_path)))
    if geojson_path is not None:
        for cam_id, cam in _read(_from_geojson, Path(geojson_path)).items():
            old = table.get(cam_id)
            update = {"name": cam.name or (old.name if old else "")}
            if old is not None and old.has_position and not cam.has_position:  # the CSV's position stands
                update |= {"lat": old.lat, "lon": old.lon}
            table[cam_id] = cam.model_copy(update=update)
    return table
