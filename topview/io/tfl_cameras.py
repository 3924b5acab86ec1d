"""Turn TfL's JamCam metadata (the /Place/Type/JamCam CSV dump and the GeoJSON) into the camera table."""

from __future__ import annotations

import ast
import csv
import json
import logging
from pathlib import Path

from topview.io.manifest import Camera
from topview.io.video import camera_id_from_name

log = logging.getLogger(__name__)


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
                cameras[cam_id] = Camera(id=cam_id, name=row.get("commonName", ""), lat=float(row["lat"]),
                                         lon=float(row["lon"]), view=props.get("view", ""))
            except (ValueError, SyntaxError, KeyError, TypeError) as err:
                log.warning("%s line %d (camera %s): unusable row, skipped: %s", path, row_no, cam_id, err)
    return cameras


def _from_geojson(path: Path) -> dict[str, Camera]:
    cameras: dict[str, Camera] = {}
    for i, feature in enumerate(json.loads(path.read_text()).get("features", [])):
        props = feature.get("properties") or {}
        cam_id = camera_id_from_name(props.get("videoUrl") or props.get("imageUrl") or props.get("id") or "")
        coords = (feature.get("geometry") or {}).get("coordinates") or []
        if cam_id is None or len(coords) < 2:
            log.warning("%s feature %d: no camera id or no coordinates, skipped", path, i)
            continue
        cameras[cam_id] = Camera(id=cam_id, name=props.get("commonName", ""), lat=float(coords[1]),
                                 lon=float(coords[0]), view=str(props.get("view", "")).replace("\\/", "/"))
    return cameras


def load_tfl_cameras(csv_path: Path | None = None, geojson_path: Path | None = None) -> dict[str, Camera]:
    """Cameras by id. The GeoJSON (newer) gives position and view; the CSV fills names and missing cameras."""
    table: dict[str, Camera] = {}
    if csv_path is not None:
        table.update(_from_csv(Path(csv_path)))
    if geojson_path is not None:
        for cam_id, cam in _from_geojson(Path(geojson_path)).items():
            old = table.get(cam_id)
            table[cam_id] = cam.model_copy(update={"name": cam.name or (old.name if old else "")})
    return table
