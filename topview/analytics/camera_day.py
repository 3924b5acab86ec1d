"""One camera's positions -> every analytics product: cleaned tokens, occupancy, contacts, hourly counts.

Pure: DataFrames in, GeoDataFrames out (the GeoPackage layers); writing is the caller's job.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from datetime import datetime

import geopandas as gpd
import numpy as np
import pandas as pd
import shapely

from topview.analytics.clean import CleaningConfig, CleaningReport, clean_trajectories
from topview.analytics.counts import OBSERVED_FIELDS, hourly_observed, observed_by_class
from topview.analytics.occupancy import occupancy_grid
from topview.analytics.positions import BNG
from topview.analytics.proximity import EPOCH, MIN_EVENT_S, counts_within_scale_error, hourly_counts, proximity
from topview.analytics.tokens import event_features, observation_tokens, occupancy_features, track_tokens


#: the cameras layer's numbers that a camera may lack (null), and its counts that may be null
NUMERIC_FIELDS = ("lon", "lat", "heading_deg", "calibration_confidence", "scale_rel_error", "along_road_rel_error",
                  "across_road_rel_error", "camera_height_m", "camera_height_spread")
COUNT_RANGE_FIELDS = ("pair_instants_low", "pair_instants_high", "contact_events_low", "contact_events_high")


@dataclass(frozen=True)
class AnalyticsConfig:
    cell_m: float = 1.0
    threshold_m: float = 2.0
    classes: tuple[str, ...] = ("person",)  # proximity between these classes (all pairs among them)
    event_gap_s: float = 1.0
    min_event_s: float = MIN_EVENT_S  # shorter contact events are flicker (see topview.analytics.proximity)
    clean: bool = True
    cleaning: CleaningConfig = field(default_factory=CleaningConfig)


@dataclass
class CameraAnalytics:
    camera_id: str
    layers: dict[str, gpd.GeoDataFrame]
    hourly: pd.DataFrame
    cleaning: CleaningReport
    summary: dict


def with_observed(hourly: pd.DataFrame, observed: pd.DataFrame) -> pd.DataFrame:
    """The contact counts per camera-hour beside each class's road users seen (an hour with vehicles and no
    people gets a row of zero contacts)."""
    out = hourly.merge(observed, on=["camera_id", "hour_start_utc"], how="outer").sort_values(
        ["camera_id", "hour_start_utc"], ignore_index=True)
    counts = ["pair_instants", "contact_events", "people_exposed", "people_observed", *OBSERVED_FIELDS.values()]
    out[counts] = out[counts].fillna(0).astype("int64")
    return out.fillna({"person_s": 0.0, "contact_s": 0.0})


def area_from_positions(pos: pd.DataFrame, pad_m: float = 1.0):
    """Without a camera model the analysed area is the hull of where road users were seen (padded)."""
    pts = shapely.multipoints(pos[["x", "y"]].to_numpy(float)) if len(pos) else None
    return shapely.convex_hull(pts).buffer(pad_m) if pts is not None else shapely.Polygon()


def analyse_camera(pos: pd.DataFrame, camera_id: str, origin_utc: datetime = EPOCH, camera: dict | None = None,
                   area=None, config: AnalyticsConfig | None = None, on_map: bool = True) -> CameraAnalytics:
    """All layers for one camera. ``pos``: positions in EPSG:27700, ``t_s`` from ``origin_utc``.

    ``camera``: attributes for the ``cameras`` layer (``name, lon, lat, easting, northing, heading_deg``...);
    ``area``: the visible-ground polygon, or None to use the hull of the positions.
    ``on_map=False``: ``pos`` and ``area`` are in the camera's own BEV metres (no heading to turn them onto the
    grid), and ``camera`` must hold its easting / northing. Cleaning, contacts and hourly counts need only
    metres; the layers that place road users on the map (observations, tracks, occupancy, camera_areas) are left
    out, and each contact event is put at the camera, its BEV midpoint kept as attributes.
    """
    cfg = config or AnalyticsConfig()
    cam = dict(camera or {})
    if not on_map and not np.isfinite([cam.get("easting", np.nan), cam.get("northing", np.nan)]).all():
        raise ValueError(f"camera {camera_id}: positions off the map need the camera's easting and northing")
    pos = pos.assign(camera_id=camera_id)
    if cfg.clean:
        pos, report = clean_trajectories(pos, cfg.cleaning)
    else:
        pos, report = pos.assign(source_track_id=pos["track_id"]), CleaningReport(
            input_tracks=int(pos["track_id"].nunique()), input_observations=len(pos))
    area_source = "camera model" if area is not None and not area.is_empty else "hull of the observations"
    if area is None or area.is_empty:
        area = area_from_positions(pos)
    occ = occupancy_grid(pos, cfg.cell_m, {camera_id: area}) if on_map else None
    prox = proximity(pos, cfg.threshold_m, cfg.classes, cfg.event_gap_s, min_event_s=cfg.min_event_s)
    hourly = with_observed(hourly_counts(pos, prox, origin_utc, cfg.classes), hourly_observed(pos, origin_utc))
    # the counts' range under the camera's stated distance error; a pair's separation runs any way, so the larger
    # of the errors along and across the road
    stated = [cam.get(k) for k in ("along_road_rel_error", "across_road_rel_error") if cam.get(k) is not None]
    ranges = counts_within_scale_error(pos, max(stated) if stated else None, cfg.threshold_m, cfg.classes,
                                       cfg.event_gap_s, min_event_s=cfg.min_event_s)
    hourly["camera_id"] = camera_id
    e, n = cam.get("easting"), cam.get("northing")
    if e is None or n is None or not np.isfinite([e, n]).all():
        c = area.centroid if not area.is_empty else shapely.Point(np.nan, np.nan)
        e, n = c.x, c.y
    point = shapely.Point(e, n)
    summary = {
        "camera_id": camera_id, "name": cam.get("name", ""), "lon": cam.get("lon"), "lat": cam.get("lat"),
        "easting": e, "northing": n, "heading_deg": cam.get("heading_deg"),
        "heading_source": cam.get("heading_source", ""), "view": cam.get("view", ""),
        "on_map": on_map, "clips": cam.get("clips", 0),
        "observations": len(pos), "tracks": int(pos["track_id"].nunique()) if len(pos) else 0,
        "people_observed": int(pos.loc[pos["class"] == "person", "track_id"].nunique()) if len(pos) else 0,
        **observed_by_class(pos),
        "pair_instants": len(prox.pairs), "contact_events": len(prox.events), **ranges,
        "people_exposed": int(pd.unique(np.r_[prox.pairs["track_a"].to_numpy(), prox.pairs["track_b"].to_numpy()]).size),
        "contact_s": len(prox.pairs) * prox.period_s, "threshold_m": cfg.threshold_m,
        "visible_area_m2": float(area.area), "area_source": area_source,
        "calibration_confidence": cam.get("calibration_confidence"), "scale_rel_error": cam.get("scale_rel_error"),
        "along_road_rel_error": cam.get("along_road_rel_error"),
        "across_road_rel_error": cam.get("across_road_rel_error"),
        "unstable_focal_clips": cam.get("unstable_focal_clips", 0), "prior_focal_clips": cam.get("prior_focal_clips", 0),
        "moved_clips": cam.get("moved_clips", 0),
        "implausible_speed_clips": cam.get("implausible_speed_clips", 0), "walking_mps": cam.get("walking_mps"),
        "camera_height_m": cam.get("camera_height_m"), "camera_height_spread": cam.get("camera_height_spread"),
        "attribution": "Powered by TfL Open Data",
    }
    crs = BNG
    events = prox.events.assign(located_at="contact midpoint")
    if not on_map:
        events = events.assign(bev_mid_x_m=events["mid_x"], bev_mid_y_m=events["mid_y"], mid_x=e, mid_y=n,
                               located_at="camera (no heading: the contact's place on the map is unknown)")
    cameras = gpd.GeoDataFrame([summary], geometry=[point], crs=crs)
    # typed columns whatever this camera lacks (a surveyed camera states no scale error): a GIS field is numeric
    # in every camera's file, not text where it happens to be empty
    for c in NUMERIC_FIELDS:
        cameras[c] = pd.to_numeric(cameras[c], errors="coerce").astype(float)
    for c in COUNT_RANGE_FIELDS:
        cameras[c] = cameras[c].astype("Int64")
    layers = {
        "cameras": cameras,
        "proximity_events": event_features(events, origin_utc, crs),
        "camera_hourly": gpd.GeoDataFrame(hourly, geometry=[point] * len(hourly), crs=crs),
    }
    if on_map:
        layers |= {
            "camera_areas": gpd.GeoDataFrame({"camera_id": [camera_id], "area_m2": [float(area.area)],
                                              "area_source": [area_source]}, geometry=[area], crs=crs),
            "observations": observation_tokens(pos, origin_utc, crs) if len(pos) else None,
            "tracks": track_tokens(pos, origin_utc, crs, prox.period_s) if len(pos) else None,
            "occupancy": occupancy_features(occ, crs),
        }
    return CameraAnalytics(camera_id, {k: v for k, v in layers.items() if v is not None}, hourly, report, summary)
