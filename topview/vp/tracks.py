"""Track-based road VP: the robust intersection of vehicle trajectory lines (as traffic-camera calibration
methods take it from vehicle motion)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from topview.frame_edge import whole_boxes
from topview.vp.lines import ransac_vp
from topview.vp.types import SceneGeometry, horizontal_line_through, no_evidence

VEHICLES = ("car", "bus", "truck", "motorcycle")


def track_axes(track_id, x, y) -> pd.DataFrame:
    """Per track (index: id) the total-least-squares line through its points: ``n``, centre ``mx, my``, direction
    ``theta`` (rad, from +x toward +y), ``travel`` (the span of evenly spread points along it) and ``curvature``
    (minor / major axis). Vectorised with groupby sums."""
    df = pd.DataFrame({"id": np.asarray(track_id), "x": np.asarray(x, float), "y": np.asarray(y, float)})
    g = df.groupby("id")
    n = g["x"].count()
    mx, my = g["x"].mean(), g["y"].mean()
    dx = df["x"] - df["id"].map(mx)
    dy = df["y"] - df["id"].map(my)
    sxx = (dx ** 2).groupby(df["id"]).sum()
    syy = (dy ** 2).groupby(df["id"]).sum()
    sxy = (dx * dy).groupby(df["id"]).sum()
    tr, det = sxx + syy, sxx * syy - sxy ** 2
    lam1 = tr / 2 + np.sqrt(np.maximum(tr ** 2 / 4 - det, 0))
    lam2 = tr - lam1
    return pd.DataFrame({"n": n, "mx": mx, "my": my, "theta": 0.5 * np.arctan2(2 * sxy, sxx - syy),
                         "travel": 2 * np.sqrt(3 * lam1 / n),
                         "curvature": np.sqrt(np.maximum(lam2, 0) / np.maximum(lam1, 1e-12))})


def trajectory_segments(tracks: pd.DataFrame, min_travel_px: float = 25.0, max_curvature: float = 0.08,
                        frame_size: tuple[int, int] | None = None) -> np.ndarray:
    """One segment (x1, y1, x2, y2) per moving, roughly straight vehicle track: the total-least-squares line
    through its box bottom-centres (the bottom-centre is what moves along the lane), spanning its travel.

    ``frame_size`` (width, height): boxes cut by the frame's edge are left out first. A vehicle entering or
    leaving the view has its box clamped to the edge, and the clamped box's bottom-centre slides along the edge
    instead of following the vehicle: on the 12 synthetic clips of ``pipelines/evaluate_geometry.py`` (true
    boxes, 2% jitter) the track VP's median error fell from 10.2 to 4.3 deg without them; on the annotated
    JamCam 03601 clip they move the reference VP 15 deg (``pipelines/evaluate_vp.py``)."""
    t = tracks
    if "class" in t:
        t = t[t["class"].isin(VEHICLES)]
    if frame_size is not None:
        t = whole_boxes(t, *frame_size)
    if t.empty:
        return np.zeros((0, 4))
    a = track_axes(t["track_id"], (t["x1"] + t["x2"]) / 2, t["y2"])
    a = a[(a["n"] >= 5) & (a["travel"] >= min_travel_px) & (a["curvature"] <= max_curvature)]
    ux, uy = np.cos(a["theta"]) * a["travel"] / 2, np.sin(a["theta"]) * a["travel"] / 2
    return np.column_stack([a["mx"] - ux, a["my"] - uy, a["mx"] + ux, a["my"] + uy]).astype(float)


def estimate_tracks(tracks: pd.DataFrame, width: int, height: int, seed: int = 0,
                    threshold_deg: float = 3.0, margin_frac: float = 0.1, edge_cut: bool = False) -> SceneGeometry:
    """Road VP from the trajectories of one clip, or of several clips of one camera (see :func:`pool_tracks`).
    ``edge_cut``: keep the boxes cut by the frame's edge (see :func:`trajectory_segments`; for the reference VP
    of the annotated clips, which is defined with them)."""
    seg = trajectory_segments(tracks, frame_size=None if edge_cut else (width, height))
    if len(seg) < 2:
        return no_evidence(width, height, "tracks", f"{len(seg)} usable straight vehicle trajectories")
    # a camera looking down sees the whole road below the horizon, so the road VP is above every trajectory
    # (with a margin: box bottom-centres drift across a vehicle as the view changes, so fitted lines meet a little
    # below the true VP)
    top = float(np.minimum(seg[:, 1], seg[:, 3]).min()) + margin_frac * height
    vp, inl, support = ransac_vp(seg, np.random.default_rng(seed), threshold_deg=threshold_deg, max_y=top)
    if abs(vp[2]) < 1e-12:
        return no_evidence(width, height, "tracks", "trajectories are parallel in the image")
    travel = np.hypot(seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1])
    share = float(support / travel.sum())
    confidence = float(np.clip(share * min(1.0, inl.sum() / 6), 0, 1))
    xy = vp[:2] / vp[2]
    return SceneGeometry(xy, horizontal_line_through(xy), "tracks", confidence,
                         {"trajectories": int(len(seg)), "inliers": int(inl.sum())})


def pool_tracks(tables: list[pd.DataFrame]) -> pd.DataFrame:
    """Concatenate several clips' tracks of one camera with track ids and frame numbers kept apart (frame k of
    one clip and frame k of another are different instants: their boxes must never meet, e.g. as occluders)."""
    out, id_offset, frame_offset = [], 0, 0
    for t in tables:
        if t.empty:
            continue
        out.append(t.assign(track_id=t["track_id"] + id_offset, frame=t["frame"] + frame_offset))
        id_offset += int(t["track_id"].max()) + 1
        frame_offset += int(t["frame"].max()) + 1
    return pd.concat(out, ignore_index=True) if out else tables[0].iloc[:0] if tables else pd.DataFrame()
