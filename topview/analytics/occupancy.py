"""Occupancy grid: per national-grid cell, class and motion state, how many observations, seconds and tracks.

Dwell is time-weighted (:func:`topview.analytics.kinematics.dwell_weights`), so a 10 fps source and a 25 fps one
give the same seconds. Cells are aligned to the grid's origin (``floor(x / cell)``), so grids from different
cameras and days line up and add. One sort of packed integer keys; no loop over cells or rows.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import shapely

from topview.analytics.kinematics import MAX_GAP_S, dwell_weights, track_key, with_motion

OCCUPANCY_COLUMNS = ["camera_id", "cell_x", "cell_y", "cell_m", "class", "state", "observations", "dwell_s",
                     "tracks"]


def occupancy_grid(pos: pd.DataFrame, cell_m: float = 1.0, areas: dict | None = None,
                   period_s: float | None = None, max_gap_s: float = MAX_GAP_S) -> pd.DataFrame:
    """One row per (camera, cell, class, moving/stationary) with observations, ``dwell_s`` and distinct tracks.

    ``pos``: ``t_s, track_id, class, x, y`` (metres) and optionally ``camera_id``, ``stationary``/``speed_mps``.
    ``areas``: camera id -> shapely Polygon (same CRS) of the visible ground; cells whose centre lies outside are
    dropped (they were never observed). ``cell_x, cell_y`` are the cell's lower-left corner.
    """
    if pos.empty:
        return pd.DataFrame(columns=OCCUPANCY_COLUMNS)
    df = with_motion(pos)  # sorted by track and time
    w = dwell_weights(df, period_s, max_gap_s)
    cam_codes, cams = pd.factorize(df["camera_id"] if "camera_id" in df else pd.Series([""] * len(df)))
    cls_codes, classes = pd.factorize(df["class"])
    state = df["stationary"].to_numpy().astype(np.int64)
    ix = np.floor(df["x"].to_numpy(float) / cell_m).astype(np.int64)
    iy = np.floor(df["y"].to_numpy(float) / cell_m).astype(np.int64)
    ix0, iy0 = ix.min(), iy.min()
    nx, ny = ix.max() - ix0 + 1, iy.max() - iy0 + 1
    ncls = len(classes)
    key = ((cam_codes * nx + (ix - ix0)) * ny + (iy - iy0)) * (ncls * 2) + cls_codes * 2 + state
    cells, inverse, n_obs = np.unique(key, return_inverse=True, return_counts=True)
    dwell = np.bincount(inverse, weights=w, minlength=len(cells))
    tk = track_key(df)
    pair = np.unique(inverse.astype(np.int64) * (tk.max() + 1) + tk)
    n_tracks = np.bincount(pair // (tk.max() + 1), minlength=len(cells))
    rest, st = np.divmod(cells, 2)
    rest, cl = np.divmod(rest, ncls)
    rest, cy = np.divmod(rest, ny)
    cam, cx = np.divmod(rest, nx)
    out = pd.DataFrame({
        "camera_id": np.asarray(cams)[cam], "cell_x": (cx + ix0) * cell_m, "cell_y": (cy + iy0) * cell_m,
        "cell_m": cell_m, "class": np.asarray(classes)[cl], "state": np.where(st == 1, "stationary", "moving"),
        "observations": n_obs, "dwell_s": dwell, "tracks": n_tracks})
    if areas:
        keep = np.zeros(len(out), bool)
        for camera, idx in out.groupby("camera_id").indices.items():
            area = areas.get(camera)
            if area is None or area.is_empty:
                keep[idx] = True
                continue
            keep[idx] = shapely.contains_xy(area, out["cell_x"].to_numpy()[idx] + cell_m / 2,
                                            out["cell_y"].to_numpy()[idx] + cell_m / 2)
        out = out[keep].reset_index(drop=True)
    return out


def cell_polygons(occupancy: pd.DataFrame) -> np.ndarray:
    """Shapely boxes of the grid cells (vectorised)."""
    x, y, s = (occupancy[c].to_numpy(float) for c in ("cell_x", "cell_y", "cell_m"))
    return shapely.box(x, y, x + s, y + s)
