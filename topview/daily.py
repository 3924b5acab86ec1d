"""A day's analytics over the pipeline's outputs: per camera-day GeoPackages, the city one, the exposure report.

Wires :mod:`topview.io.runs` (read back) -> :mod:`topview.analytics` (pure) -> :mod:`topview.outputs` (write).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from datetime import date, datetime, time, timezone
from pathlib import Path

import numpy as np
import pandas as pd
import shapely

from topview.analytics.camera_day import AnalyticsConfig, CameraAnalytics, analyse_camera
from topview.analytics.positions import from_observations, seconds_since
from topview.camera.calibrate import SCALE_ERROR_WARN
from topview.geo.transform import lonlat_to_bng
from topview.geometry.observations import (IMPLAUSIBLE_WARN_SHARE, MIN_WALKERS, WALKING_BAND_MPS,
                                           outside_walking_band)
from topview.io.manifest import Manifest
from topview.io.runs import RunRecord, find_runs
from topview.outputs.geopackage import merge_layers, write_geopackage

log = logging.getLogger(__name__)
#: clips of one camera-day get track ids clip_index * this + track_id, unique within the camera-day
TRACK_ID_STRIDE = 1_000_000
#: a camera-day whose clips' camera heights are this far apart (tallest / lowest) is reported as a problem
HEIGHT_SPREAD_WARN = 1.5


@dataclass
class DayResult:
    day: date
    cameras: pd.DataFrame  # one row per camera (the cameras layer's attributes)
    hourly: pd.DataFrame  # per camera and hour
    gpkg_files: list[Path] = field(default_factory=list)
    city_gpkg: Path | None = None
    problems: list[str] = field(default_factory=list)


def camera_day_positions(runs: list[RunRecord], origin: datetime,
                         problems: list[str]) -> tuple[pd.DataFrame, object, bool]:
    """One camera's clips as one positions table (t_s from ``origin``), the union of their visible areas, and
    whether both are on the national grid.

    A camera none of whose clips has a heading (TfL publishes none) is taken in its own BEV metres: its
    distances, and so its proximity counts, are as good as any camera's; only where its road users stand on the
    map is unknown. A camera with a heading on some clips only is mapped from those."""
    on_map = any(r.pose is not None for r in runs)
    parts, areas = [], []
    for i, run in enumerate(sorted(runs, key=lambda r: r.start_utc or origin)):
        try:
            obs = run.tracks()
        except Exception as err:  # noqa: BLE001 - any unreadable parquet: report it, keep the day going
            problems.append(f"{run.folder / 'tracks.parquet'}: unreadable ({err}); skipped")
            continue
        pos = from_observations(obs, run.camera_id, run.clip, seconds_since(origin, run.start_utc), run.pose,
                                on_map=on_map)
        if pos.empty:
            if len(obs) and on_map:
                problems.append(f"{run.folder}: no map coordinates (no heading for this clip, where the camera's "
                                "other clips have one); not in the GIS outputs")
            continue
        pos["track_id"] = pos["track_id"] + i * TRACK_ID_STRIDE
        parts.append(pos)
        areas.append(run.visible_area_bng() if on_map else run.visible_area_bev())
    pos = pd.concat(parts, ignore_index=True) if parts else pd.DataFrame()
    area = shapely.union_all([a for a in areas if not a.is_empty]) if areas else shapely.Polygon()
    if area.geom_type == "MultiPolygon":  # a camera that moved between clips: keep the hull of both views
        area = area.convex_hull
    return pos, area, on_map


def clip_heights(runs: list[RunRecord]) -> list[float]:
    """The camera heights the clips were calibrated at (clips without a calibration have none)."""
    return [float(r.calibration["camera_height_m"]) for r in runs
            if r.calibration and r.calibration.get("camera_height_m") is not None]


def calibration_quality(runs: list[RunRecord]) -> dict:
    """How far a camera-day's metric calibrations can be trusted, for the cameras layer: the least confident
    clip's confidence, how many clips' focal lengths moved under half a pixel of resampling
    (``calibration.json``'s ``stability``), how many took the field-of-view prior (stable, but a guess), in how
    many the camera moved or showed no view for a while, so that only the view each held longest was placed
    (``steady_view``), how many
    gave more than a few speeds no road user can reach (``speed_check``: a wrong scale or horizon), the
    largest relative error a clip's size evidence states for its scale (``scale_rel_error``) and for its distances
    along and across the road with the focal length's share (``along_road_rel_error``: speeds too; and
    ``across_road_rel_error``), the median camera
    height, and how far the clips disagree on it (the largest over the smallest; one camera on one
    pole has one height, so a spread of 1.5x or more says the calibrations are not to be trusted)."""
    records = [r.calibration for r in runs if r.calibration]
    confidence = [float(c["confidence"]) for c in records if c.get("confidence") is not None]
    heights = clip_heights(runs)

    def worst(key):  # the largest stated error over the clips that state one
        stated = [float(c[key]) for c in records if c.get(key) is not None]
        return max(stated) if stated else None

    return {"calibration_confidence": min(confidence) if confidence else None,
            "scale_rel_error": worst("scale_rel_error"),
            "along_road_rel_error": worst("along_road_rel_error"),
            "across_road_rel_error": worst("across_road_rel_error"),
            "unstable_focal_clips": sum(1 for c in records if (c.get("stability") or {}).get("stable") is False),
            "prior_focal_clips": sum(1 for c in records if "prior" in (c.get("focal_source") or "")),
            "moved_clips": sum(1 for c in records if c.get("steady_view")),
            "implausible_speed_clips": sum(1 for c in records if (c.get("speed_check") or {}).get(
                "implausible_share", 0.0) > IMPLAUSIBLE_WARN_SHARE),
            "walking_mps": _walking_mps(records),
            "camera_height_m": float(pd.Series(heights).median()) if heights else None,
            "camera_height_spread": max(heights) / min(heights) if len(heights) > 1 and min(heights) > 0 else None}


def _walking_mps(records: list[dict]) -> float | None:
    """How fast the camera-day's people walk under its calibrations: the clips' walkers' medians (``speed_check``'s
    ``walking_mps``), weighted by how many walkers each has; None with fewer than MIN_WALKERS walkers in all."""
    clips = [(c["speed_check"]["walking_mps"], c["speed_check"]["walkers"]) for c in records
             if (c.get("speed_check") or {}).get("walking_mps") is not None]
    if sum(n for _, n in clips) < MIN_WALKERS:
        return None
    return float(np.average([m for m, _ in clips], weights=[n for _, n in clips]))


def analyse_day(manifest: Manifest, day: date, out_dir: Path | str, runs_root: Path | str | None = None,
                config: AnalyticsConfig | None = None) -> DayResult:
    """Analyse every camera with runs on ``day``; write ``<out>/<day>/<camera>.gpkg`` and ``<out>/<day>/london.gpkg``."""
    cfg = config or AnalyticsConfig(cell_m=manifest.analytics.grid_cell_m,
                                    threshold_m=manifest.analytics.proximity_threshold_m,
                                    min_event_s=manifest.analytics.min_event_s)
    root = Path(runs_root) if runs_root else manifest.resolve(manifest.outputs.root)
    problems: list[str] = [f"{manifest.source}: {problem}; that camera entry is left out"
                           for _, problem in manifest.camera_problems]
    runs = find_runs(root, day, problems)
    origin = datetime.combine(day, time(0), tzinfo=timezone.utc)
    table = manifest.camera_table()
    out = Path(out_dir) / f"{day:%Y-%m-%d}"
    by_camera: dict[str, list[RunRecord]] = {}
    for run in runs:
        by_camera.setdefault(run.camera_id, []).append(run)
    results: list[CameraAnalytics] = []
    files, off_map = [], []
    for camera_id, camera_runs in sorted(by_camera.items()):
        pos, area, on_map = camera_day_positions(camera_runs, origin, problems)
        if pos.empty:
            continue
        cam = table.get(camera_id)
        if not on_map and (cam is None or not cam.has_position):
            problems.append(f"{camera_id}: no lat/lon (in the manifest or TfL's metadata) and no heading: not in "
                            "the GIS outputs or the report")
            continue
        if not on_map:
            off_map.append(camera_id)
        attrs = {"clips": len(camera_runs)}
        # where the clips placed the camera (its lat/lon, or where its survey in a map CRS puts it), else the table's
        placed = next((r for r in camera_runs if r.pose is not None), None)
        pose = placed.pose if placed is not None else None
        if pose is not None or (cam is not None and cam.has_position):
            lon, lat = pose[:2] if pose is not None else (cam.lon, cam.lat)
            e, n = lonlat_to_bng(lon, lat)
            attrs |= {"lon": lon, "lat": lat, "easting": float(e), "northing": float(n),
                      "heading_deg": pose[2] if pose else None,
                      "heading_source": (placed.calibration.get("heading_source") or "") if placed else ""}
        if cam is not None:
            attrs |= {"name": cam.name or "", "view": cam.view or ""}
        attrs |= calibration_quality(camera_runs)
        if (attrs["camera_height_spread"] or 0) >= HEIGHT_SPREAD_WARN:
            heights = sorted(clip_heights(camera_runs))
            problems.append(f"{camera_id}: its {len(heights)} clips put the camera {heights[0]:.1f}-{heights[-1]:.1f} m "
                            f"high ({attrs['camera_height_spread']:.1f}x apart, where one pole has one height): its "
                            "distances and contacts are uncertain; pool its clips (topview camera CLIP --pool ... "
                            "--save) or survey it")
        walking = attrs["walking_mps"]  # None below MIN_WALKERS walkers
        if walking is not None and outside_walking_band(walking):
            problems.append(f"{camera_id}: its people walk at {walking:.2f} m/s under its calibration, where people "
                            f"walk {WALKING_BAND_MPS[0]:g}-{WALKING_BAND_MPS[1]:g} m/s: its distances along their "
                            "paths, and so its contacts, are likely off (the focal length or the height); survey it")
        if (attrs["scale_rel_error"] or 0) >= SCALE_ERROR_WARN:
            problems.append(f"{camera_id}: the size evidence of its clips (road users, lanes) disagrees, a "
                            f"{attrs['scale_rel_error']:.0%} error on its scale (calibration.json's scale_rel_error): "
                            "its distances and 2 m contacts are that uncertain; pool its clips or survey it")
        if attrs["moved_clips"]:
            problems.append(f"{camera_id}: the camera moved (a PTZ pan, zoom or preset change) or showed no view "
                            f"during {attrs['moved_clips']} of its clips: only the view each held longest was placed, "
                            "so its counts leave out the rest of those clips")
        result = analyse_camera(pos, camera_id, origin, attrs, area, cfg, on_map=on_map)
        path = write_geopackage(out / f"{camera_id}.gpkg", result.layers,
                                {"camera_id": camera_id, "date": f"{day:%Y-%m-%d}", "crs": "EPSG:27700"})
        files.append(path)
        results.append(result)
        log.info("%s: %d observations, %d contact events -> %s", camera_id, len(pos),
                 result.summary["contact_events"], path)
    if off_map:  # one line for them all: most TfL cameras are like this until someone sets their headings
        shown = ", ".join(off_map[:20]) + (f" and {len(off_map) - 20} more" if len(off_map) > 20 else "")
        problems.append(f"{len(off_map)} camera(s) without a heading (set heading_deg or calibration."
                        "road_bearing_deg in the manifest; with road_bearing_of: traffic, a clip whose vehicles go "
                        f"both ways gets none): {shown}. Their contacts and hourly counts are measured in each camera's "
                        "own BEV metres; their road users are not placed on the map")
    cameras = pd.DataFrame([r.summary | {"cleaning": r.cleaning.as_dict()} for r in results])
    hourly = pd.concat([r.hourly for r in results], ignore_index=True) if results else pd.DataFrame()
    city = None
    if results:
        city = write_geopackage(out / "london.gpkg", merge_layers([r.layers for r in results]),
                                {"date": f"{day:%Y-%m-%d}", "cameras": len(results), "crs": "EPSG:27700"})
    for p in problems:
        log.warning(p)
    return DayResult(day, cameras, hourly, files, city, problems)


def report_day(manifest: Manifest, day: date, out_dir: Path | str, runs_root: Path | str | None = None,
               config: AnalyticsConfig | None = None) -> tuple[DayResult, dict[str, Path]]:
    """:func:`analyse_day`, then the report (map, CSV, HTML) in ``<out_dir>/<day>/``; no report without cameras."""
    from topview.outputs.report import write_report

    result = analyse_day(manifest, day, out_dir, runs_root, config)
    if result.cameras.empty:
        return result, {}
    bg = pd.DataFrame([(c.id, c.lon, c.lat) for c in manifest.camera_table().values() if c.has_position],
                      columns=["camera_id", "lon", "lat"])
    if len(bg):
        bg["easting"], bg["northing"] = lonlat_to_bng(bg["lon"].to_numpy(), bg["lat"].to_numpy())
    threshold = config.threshold_m if config else manifest.analytics.proximity_threshold_m
    files = write_report(Path(out_dir) / f"{day:%Y-%m-%d}", f"{day:%Y-%m-%d}", result.cameras, result.hourly, bg,
                         threshold_m=threshold,
                         gpkg_files=result.gpkg_files + ([result.city_gpkg] if result.city_gpkg else []),
                         problems=result.problems)
    return result, files
