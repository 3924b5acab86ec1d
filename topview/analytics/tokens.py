"""Tokens: the cleaned trajectories as GIS features (one per observation, one per track).

Built with shapely's vectorised constructors (``points``, ``linestrings(indices=...)``, ``polygons``), never a
loop over rows.
"""

from __future__ import annotations

from datetime import datetime

import geopandas as gpd
import numpy as np
import pandas as pd
import shapely

from topview.analytics.kinematics import dwell_weights, track_key, with_motion
from topview.analytics.occupancy import cell_polygons
from topview.analytics.positions import BNG
from topview.analytics.proximity import EPOCH
from topview.geometry.box3d import class_sizes


def _utc(origin: datetime, t_s) -> pd.Series:
    return pd.Timestamp(origin) + pd.to_timedelta(np.asarray(t_s, float), unit="s")


def observation_tokens(pos: pd.DataFrame, origin_utc: datetime = EPOCH, crs: str = BNG) -> gpd.GeoDataFrame:
    """One row per track per instant: class, 3D box size, footprint, position, speed, stationary; Point geometry."""
    df = with_motion(pos)
    size = class_sizes(df["class"])
    cols = ["length_m", "width_m", "height_m"]
    if set(cols) <= set(df):  # the sizes the geometry stage used; a row without one takes its track's
        used = df[cols].astype(float).groupby(track_key(df)).transform("first").to_numpy(float)
        size = np.where(np.isfinite(used), used, size)
    out = pd.DataFrame({"camera_id": df["camera_id"] if "camera_id" in df else "",
                        "track_id": df["track_id"], "class": df["class"], "t_s": df["t_s"],
                        "time_utc": _utc(origin_utc, df["t_s"]).to_numpy()})
    for col in ("clip", "frame", "source_track_id", "x_m", "y_m", "heading_deg"):
        if col in df:
            out[col] = df[col].to_numpy()
    out["easting"], out["northing"] = df["x"].to_numpy(), df["y"].to_numpy()
    if crs == BNG:
        from topview.geo.transform import bng_to_lonlat

        out["lon"], out["lat"] = bng_to_lonlat(out["easting"].to_numpy(), out["northing"].to_numpy())
    out["speed_mps"], out["stationary"] = df["speed_mps"].to_numpy(), df["stationary"].to_numpy()
    out["length_m"], out["width_m"], out["height_m"] = size[:, 0], size[:, 1], size[:, 2]
    geometry = shapely.points(out["easting"].to_numpy(), out["northing"].to_numpy())
    if "footprint_bng" in df:
        fp = np.stack(df["footprint_bng"].to_numpy()).reshape(-1, 4, 2)
        ok = np.isfinite(fp).all((1, 2))
        rings = np.concatenate([fp, fp[:, :1]], axis=1)
        wkt = np.full(len(df), None, dtype=object)
        if ok.any():
            wkt[ok] = shapely.to_wkt(shapely.polygons(rings[ok]), rounding_precision=3)
        out["footprint_wkt"] = wkt
    return gpd.GeoDataFrame(out, geometry=geometry, crs=crs)


def track_tokens(pos: pd.DataFrame, origin_utc: datetime = EPOCH, crs: str = BNG,
                 period_s: float | None = None) -> gpd.GeoDataFrame:
    """One row per track: LineString, class, first/last time, tracked seconds, length, mean speed, share stationary.

    Length is measured on the smoothed path (a rolling median over about a second), since raw detector positions
    zig-zag and would inflate it.
    """
    df = with_motion(pos)  # sorted by track and time
    key = track_key(df)
    w = dwell_weights(df, period_s)
    k = 9 if len(df) > 0 and (df.groupby(key).size().median() >= 25) else 3
    sx = df.groupby(key)["x"].rolling(k, center=True, min_periods=1).median().to_numpy()
    sy = df.groupby(key)["y"].rolling(k, center=True, min_periods=1).median().to_numpy()
    same = np.r_[False, key[1:] == key[:-1]]
    step = np.where(same, np.hypot(np.diff(sx, prepend=sx[:1]), np.diff(sy, prepend=sy[:1])), 0.0)
    g = pd.DataFrame({"key": key, "camera_id": df["camera_id"] if "camera_id" in df else "",
                      "track_id": df["track_id"], "class": df["class"], "t": df["t_s"], "w": w,
                      "still_w": w * df["stationary"].to_numpy(), "step": step,
                      "src": df["source_track_id"] if "source_track_id" in df else df["track_id"]}).groupby("key")
    tr = g.agg(camera_id=("camera_id", "first"), track_id=("track_id", "first"), **{"class": ("class", "first")},
               first_s=("t", "min"), last_s=("t", "max"), observations=("t", "size"), tracked_s=("w", "sum"),
               still_s=("still_w", "sum"), length_m=("step", "sum"), fragments=("src", "nunique"))
    tr["first_utc"], tr["last_utc"] = _utc(origin_utc, tr["first_s"]).to_numpy(), _utc(origin_utc, tr["last_s"]).to_numpy()
    span = (tr["last_s"] - tr["first_s"]).to_numpy()
    with np.errstate(invalid="ignore", divide="ignore"):
        tr["mean_speed_mps"] = np.where(span > 0, tr["length_m"] / span, 0.0)
    tr["stationary_share"] = (tr["still_s"] / tr["tracked_s"]).fillna(0.0)
    coords = np.column_stack([sx, sy])
    # a LineString needs two points: repeat the single observation of a one-point track
    n = np.bincount(key)
    solo = np.flatnonzero(n[key] == 1)
    coords = np.concatenate([coords, coords[solo]])
    idx = np.concatenate([key, key[solo]])
    order = np.argsort(idx, kind="stable")
    lines = shapely.linestrings(coords[order], indices=idx[order])
    tr = tr.drop(columns=["still_s"]).reset_index(drop=True)
    return gpd.GeoDataFrame(tr, geometry=lines, crs=crs)


def occupancy_features(occupancy: pd.DataFrame, crs: str = BNG) -> gpd.GeoDataFrame:
    return gpd.GeoDataFrame(occupancy.reset_index(drop=True), geometry=cell_polygons(occupancy), crs=crs)


def event_features(events: pd.DataFrame, origin_utc: datetime = EPOCH, crs: str = BNG) -> gpd.GeoDataFrame:
    ev = events.copy()
    ev["start_utc"], ev["end_utc"] = _utc(origin_utc, ev["start_s"]).to_numpy(), _utc(origin_utc, ev["end_s"]).to_numpy()
    geometry = shapely.points(ev["mid_x"].to_numpy(float), ev["mid_y"].to_numpy(float))
    return gpd.GeoDataFrame(ev.drop(columns=["mid_x", "mid_y"]), geometry=geometry, crs=crs)
