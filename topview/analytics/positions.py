"""Positions tables: the analytics' one input (``t_s, track_id, class, x, y`` metres in a projected CRS).

From the pipeline's Observations (BEV + easting/northing) or from any table an analyst brings, in any metric CRS.
"""

from __future__ import annotations

from datetime import datetime

import numpy as np
import pandas as pd

from topview.classes import ROAD_USER_CLASSES
from topview.camera.visible import MAX_GROUND_M_PER_PX

REQUIRED = ("t_s", "track_id", "class", "x", "y")
BNG = "EPSG:27700"


class PositionsError(ValueError):
    """A positions table that cannot be analysed; the message names the file and the problem."""


def check_positions(pos: pd.DataFrame, source: str = "positions") -> pd.DataFrame:
    """The table with the required columns typed, rows without a finite position dropped; clear errors."""
    missing = [c for c in REQUIRED if c not in pos]
    if missing:
        raise PositionsError(f"{source}: missing column(s) {', '.join(missing)}; need {', '.join(REQUIRED)} "
                             f"(has {', '.join(map(str, pos.columns)) or 'none'})")
    out = pos.copy()
    for c in ("t_s", "x", "y"):
        out[c] = pd.to_numeric(out[c], errors="coerce").astype(float)
    out["track_id"] = pd.to_numeric(out["track_id"], errors="coerce")
    if out["track_id"].isna().any():
        raise PositionsError(f"{source}: track_id must be an integer in every row")
    out["track_id"] = out["track_id"].astype(np.int64)
    out["class"] = out["class"].astype(str)
    unknown = sorted(set(out["class"]) - set(ROAD_USER_CLASSES))
    if unknown:
        raise PositionsError(f"{source}: unknown class(es) {unknown}; use {list(ROAD_USER_CLASSES)}")
    ok = np.isfinite(out[["t_s", "x", "y"]].to_numpy()).all(1)
    return out[ok].reset_index(drop=True)


def to_bng(pos: pd.DataFrame, crs: str) -> pd.DataFrame:
    """Positions reprojected to the British National Grid (a no-op when already there)."""
    from topview.geo.transform import crs_to_bng

    try:
        x, y = crs_to_bng(pos["x"].to_numpy(), pos["y"].to_numpy(), crs)
    except ValueError as err:
        raise PositionsError(str(err)) from err
    return pos.assign(x=x, y=y)


def from_observations(obs: pd.DataFrame, camera_id: str, clip: str, day_offset_s: float,
                      pose: tuple[float, float, float] | None, on_map: bool = True) -> pd.DataFrame:
    """One clip's Observations as positions in EPSG:27700, ``t_s`` counted from the camera-day's origin.

    ``pose`` (camera lon, lat, heading) turns the BEV footprints into national-grid ones; without it (or without
    easting/northing) there is nothing to place on the map and the table is empty. ``on_map=False``: the
    positions in the camera's own BEV metres instead (a camera without a heading): distances, and so proximity
    counts, are the same in any frame of metres; only their place on the map is unknown.
    """
    x_col, y_col = ("easting", "northing") if on_map else ("x_m", "y_m")
    if obs.empty or x_col not in obs or obs[x_col].isna().all():
        return pd.DataFrame(columns=list(REQUIRED))
    keep = obs[np.isfinite(obs[x_col].to_numpy(float))]
    if "ground_m_per_px" in keep:
        # beyond where the ground is measured (a pixel there is metres of ground): no place, no distance
        keep = keep[~(keep["ground_m_per_px"].to_numpy(float) > MAX_GROUND_M_PER_PX)]
    pos = pd.DataFrame({
        "camera_id": camera_id, "clip": clip, "frame": keep["frame"].to_numpy(),
        "t_s": keep["t_s"].to_numpy(float) + day_offset_s, "clip_t_s": keep["t_s"].to_numpy(float),
        "track_id": keep["track_id"].to_numpy(np.int64), "class": keep["class"].astype(str).to_numpy(),
        "x": keep[x_col].to_numpy(float), "y": keep[y_col].to_numpy(float),
        "x_m": keep["x_m"].to_numpy(float), "y_m": keep["y_m"].to_numpy(float),
        "range_m": np.hypot(keep["x_m"], keep["y_m"]).to_numpy(),
        "speed_mps": keep["speed_mps"].to_numpy(float) if "speed_mps" in keep else np.nan,
        "stationary": keep["stationary"].to_numpy(bool) if "stationary" in keep else False,
        "heading_deg": keep["heading_deg"].to_numpy(float) if "heading_deg" in keep else np.nan,
    })
    for col in ("length_m", "width_m", "height_m"):  # the 3D box size the geometry stage fitted with
        if col in keep:
            pos[col] = keep[col].to_numpy(float)
    if on_map and pose is not None and "footprint_m" in keep:
        from topview.geo.transform import bev_to_bng

        fp = np.stack(keep["footprint_m"].to_numpy()).reshape(-1, 4, 2)
        e, n = bev_to_bng(fp[..., 0], fp[..., 1], *pose)
        pos["footprint_bng"] = list(np.stack([e, n], -1).reshape(-1, 8))
    return pos


def seconds_since(origin: datetime, when: datetime | None) -> float:
    return (when - origin).total_seconds() if when is not None else 0.0
