"""Motion-based road VP: corner features followed through the clip by optical flow (KLT), as the traffic-camera
calibration of Dubská et al. takes its first VP from vehicle motion. In ``auto`` it confirms the line VP it agrees
with and stands in where there are no lines (:func:`topview.vp.auto.estimate_auto`).

A point fixed on a vehicle that drives straight moves along a 3D line parallel to the road, so its image track
runs exactly through the road VP. A box's bottom-centre does not: it slides across the vehicle as the view of it
turns, and a box cut by the frame edge stops following the vehicle at all, so trajectories of boxes meet below
and beside the VP (:mod:`topview.vp.tracks`). Features are only seeded inside the vehicles' boxes of the frame,
so pedestrians and swaying trees do not vote; the per-frame loop is the decode loop's, every feature of a frame
is moved at once.
"""

from __future__ import annotations

import cv2
import numpy as np
import pandas as pd

from topview.vp.lines import ransac_vp
from topview.vp.tracks import VEHICLES, track_axes
from topview.vp.types import SceneGeometry, horizontal_line_through, is_far_vp, no_evidence

#: pyramidal Lucas-Kanade settings: an 11 px window over 3 pyramid levels follows ~20 px a frame (a car at 50 km/h
#: 10 m from a 352x288 camera moves ~10 px a frame at 25 fps). Measured here while choosing them: with 150 features
#: 1.3 ms a frame, against 4.1 ms for a 15 px window over 4 levels and 300 features, whose motion VP was no better
#: (median 0.89 against 0.57 deg on the 12 synthetic clips, 2.4 against 1.3 deg on JamCam 07355)
LK_PARAMS = dict(winSize=(11, 11), maxLevel=2,
                 criteria=(cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 20, 0.03))
MAX_BACKTRACK_PX = 0.5  # forward-backward check: a feature that does not come back to itself was lost


class FeatureTracer:
    """Follows corner features from frame to frame; :meth:`points` gives every position as (id, frame, x, y).

    Call :meth:`update` with each decoded frame in order (a frame stride is fine) and, where known, that frame's
    vehicle boxes (N, 4): new features are only seeded inside them. Without boxes they are seeded anywhere.
    ``max_points``: it stops once it holds this many positions (32 bytes each; the default, 64 MB, is about 9
    minutes of 25 fps video at 150 features), so a long clip does not grow without bound; ``stopped_at`` then
    says at which frame. A 10-second JamCam clip holds about 37,000.
    """

    def __init__(self, max_features: int = 150, seed_every: int = 5, min_distance_px: float = 5.0,
                 quality: float = 0.01, max_points: int = 2_000_000):
        self.max_features, self.seed_every = max_features, seed_every
        self.min_distance_px, self.quality = min_distance_px, quality
        self.max_points, self.stopped_at = max_points, None
        self._held = 0
        self._prev: np.ndarray | None = None
        self._pts = np.zeros((0, 1, 2), np.float32)
        self._ids = np.zeros(0, np.int64)
        self._next_id = 0
        self._seen = 0
        self._rows: list[np.ndarray] = []  # per frame (k, 4): id, frame, x, y

    def update(self, image: np.ndarray, frame: int, boxes: np.ndarray | None = None) -> None:
        if self.stopped_at is not None:
            return
        if self._held >= self.max_points:
            self.stopped_at = frame
            return
        gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        if self._prev is not None and len(self._pts):
            nxt, ok, _ = cv2.calcOpticalFlowPyrLK(self._prev, gray, self._pts, None, **LK_PARAMS)
            back, ok_back, _ = cv2.calcOpticalFlowPyrLK(gray, self._prev, nxt, None, **LK_PARAMS)
            good = (ok.ravel() == 1) & (ok_back.ravel() == 1)
            good &= np.linalg.norm((back - self._pts).reshape(-1, 2), axis=1) < MAX_BACKTRACK_PX
            inside = (nxt[:, 0, 0] >= 0) & (nxt[:, 0, 1] >= 0) & (nxt[:, 0, 0] < gray.shape[1]) & \
                (nxt[:, 0, 1] < gray.shape[0])
            good &= inside
            self._pts, self._ids = nxt[good], self._ids[good]
        if self._seen % self.seed_every == 0 and (boxes is None or len(boxes)):
            self._seed(gray, boxes)
        self._seen += 1
        self._prev = gray
        if len(self._ids):
            p = self._pts.reshape(-1, 2)
            self._rows.append(np.column_stack([self._ids, np.full(len(p), frame), p[:, 0], p[:, 1]]))
            self._held += len(p)

    def _seed(self, gray: np.ndarray, boxes: np.ndarray | None) -> None:
        room = self.max_features - len(self._ids)
        if room <= 0:
            return
        mask = np.zeros(gray.shape, np.uint8)
        if boxes is None:
            mask[:] = 255
        else:
            b = np.round(np.asarray(boxes, float)).astype(int)
            b[:, [0, 2]] = np.clip(b[:, [0, 2]], 0, gray.shape[1])
            b[:, [1, 3]] = np.clip(b[:, [1, 3]], 0, gray.shape[0])
            for x1, y1, x2, y2 in b:  # a few boxes a frame
                mask[y1:y2, x1:x2] = 255
        if len(self._pts):  # no new feature on top of a followed one: their pixels, dilated by the spacing
            followed = np.zeros(gray.shape, np.uint8)
            xy = np.clip(np.round(self._pts.reshape(-1, 2)).astype(int), 0, [gray.shape[1] - 1, gray.shape[0] - 1])
            followed[xy[:, 1], xy[:, 0]] = 1
            r = int(self.min_distance_px)
            disk = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
            mask[cv2.dilate(followed, disk) > 0] = 0
        new = cv2.goodFeaturesToTrack(gray, room, self.quality, self.min_distance_px, mask=mask)
        if new is None:
            return
        self._pts = np.vstack([self._pts, new.astype(np.float32)])
        self._ids = np.concatenate([self._ids, self._next_id + np.arange(len(new))])
        self._next_id += len(new)

    def points(self) -> pd.DataFrame:
        if not self._rows:
            return pd.DataFrame({"id": np.zeros(0, np.int64), "frame": np.zeros(0, np.int64),
                                 "x": np.zeros(0), "y": np.zeros(0)})
        a = np.vstack(self._rows)
        return pd.DataFrame({"id": a[:, 0].astype(np.int64), "frame": a[:, 1].astype(np.int64), "x": a[:, 2],
                             "y": a[:, 3]})


def motion_segments(points: pd.DataFrame, tracks: pd.DataFrame | None = None, min_points: int = 12,
                    min_travel_px: float = 15.0, max_curvature: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """One segment (x1, y1, x2, y2) per feature that moved far and straight (the total-least-squares line through
    its positions, spanning its travel), and the vehicle carrying it (:func:`carried_by`; -1 without ``tracks``).
    With ``tracks``, features on no track's box are left out (they were on a detection the tracker did not
    confirm). Parked vehicles' and the background's features do not move; turning ones are not straight."""
    if points.empty:
        return np.zeros((0, 4)), np.zeros(0, np.int64)
    a = track_axes(points["id"], points["x"], points["y"])
    a = a[(a["n"] >= min_points) & (a["travel"] >= min_travel_px) & (a["curvature"] <= max_curvature)]
    vehicle = pd.Series(-1, index=a.index, dtype=np.int64)
    if tracks is not None:
        vehicle = carried_by(points[points["id"].isin(a.index)], tracks).reindex(a.index)
        a, vehicle = a[vehicle.notna()], vehicle.dropna().astype(np.int64)
    ux, uy = np.cos(a["theta"]) * a["travel"] / 2, np.sin(a["theta"]) * a["travel"] / 2
    seg = np.column_stack([a["mx"] - ux, a["my"] - uy, a["mx"] + ux, a["my"] + uy]).astype(float)
    return seg, vehicle.to_numpy()


def carried_by(points: pd.DataFrame, tracks: pd.DataFrame) -> pd.Series:
    """Per feature id, the track id of the smallest vehicle box that holds the feature halfway through its life
    (one merge on the frame, no loop); features on none are missing. Not where it was first seen: most features
    are seeded on the first frame, before the tracker has confirmed any track."""
    if points.empty:
        return pd.Series([], dtype=np.int64)
    p = points.sort_values(["id", "frame"], kind="stable")
    start = np.flatnonzero(np.r_[True, p["id"].to_numpy()[1:] != p["id"].to_numpy()[:-1]])
    count = np.diff(np.r_[start, len(p)])
    middle = p.iloc[start + count // 2]
    t = tracks[tracks["class"].isin(VEHICLES)] if "class" in tracks else tracks
    m = middle.merge(t[["frame", "track_id", "x1", "y1", "x2", "y2"]], on="frame")
    m = m[(m["x"] >= m["x1"]) & (m["x"] <= m["x2"]) & (m["y"] >= m["y1"]) & (m["y"] <= m["y2"])]
    m = m.assign(area=(m["x2"] - m["x1"]) * (m["y2"] - m["y1"])).sort_values("area").drop_duplicates("id")
    return m.set_index("id")["track_id"]


def estimate_motion(segments: np.ndarray, width: int, height: int, vehicles: np.ndarray | None = None,
                    seed: int = 0, threshold_deg: float = 3.0, min_vehicles: int = 6) -> SceneGeometry:
    """Road VP as the best-supported intersection of the motion segments (RANSAC; a feature agrees within
    ``threshold_deg``: at 352x288 a corner followed over a few dozen pixels wanders by a pixel or two. Measured
    while choosing, on the 12 synthetic clips of ``pipelines/evaluate_geometry.py``: 3 deg gave a median error
    of 0.57 deg (worst 3.2), 1.5 deg 0.82 (worst 12.7); one vote per feature instead of per vehicle, 0.74 (worst
    110)).

    With ``vehicles`` (each segment's vehicle, from :func:`motion_segments`) every vehicle has one vote, shared by
    its features: a bus carries dozens of corners, a car a handful, and one bus crossing the view must not
    outvote the traffic along the road (as in :func:`topview.vp.auto._track_vote`). Confidence: the supporting
    vehicles' share of all, cut where fewer than ``min_vehicles`` agree (without ``vehicles``: the features'
    share of the travel, cut below ``min_vehicles`` x 10 features)."""
    seg = np.asarray(segments, float).reshape(-1, 4)
    if len(seg) < 2:
        return no_evidence(width, height, "motion", f"{len(seg)} features moved far and straight")
    if vehicles is not None and len(vehicles) == len(seg) and (np.asarray(vehicles) >= 0).all():
        ids, inverse, counts = np.unique(vehicles, return_inverse=True, return_counts=True)
        votes = 1.0 / counts[inverse]
        needed = min_vehicles
    else:
        votes, ids, inverse, needed = None, None, None, min_vehicles * 10
    # a camera looking down sees the road below its horizon: the road VP is above the moving features
    top = float(np.minimum(seg[:, 1], seg[:, 3]).min())
    vp, inl, support = ransac_vp(seg, np.random.default_rng(seed), threshold_deg=threshold_deg, max_y=top,
                                 votes=votes)
    if not np.any(vp):
        return no_evidence(width, height, "motion", "no two feature tracks meet above the moving features (a "
                                                    "camera looking down sees the road VP above the road)")
    if abs(vp[2]) < 1e-12:
        return no_evidence(width, height, "motion", "the feature tracks are parallel in the image")
    if votes is not None and len(np.unique(inverse[inl])) < 2:
        # one vehicle's features run side by side: where they meet is noise (a synthetic clip's single car put
        # the VP 156 deg off, below the image)
        return no_evidence(width, height, "motion", "the features of fewer than two vehicles agree on a VP")
    xy = vp[:2] / vp[2]
    if xy[1] > top and not is_far_vp(xy, width, height):
        # the refit on the inliers left the search's bound: the lines meet among the features themselves (seen on
        # a synthetic clip whose features were all on far vehicles near the VP: 12.7 deg off)
        return no_evidence(width, height, "motion", f"the feature tracks meet at y = {xy[1]:.0f} px, among the "
                                                    f"moving features (top {top:.0f} px), not above them")
    if votes is not None:
        share, agreeing = float(support / len(ids)), float(support)
    else:
        travel = np.hypot(seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1])
        share, agreeing = float(support / travel.sum()), float(inl.sum())
    confidence = float(np.clip(share * min(1.0, agreeing / needed), 0, 1))
    extra = {"features": int(len(seg)), "inliers": int(inl.sum())}
    if votes is not None:
        extra.update(vehicles=int(len(ids)), agreeing_vehicles=round(agreeing, 2))
    return SceneGeometry(xy, horizontal_line_through(xy), "motion", confidence, extra)


def motion_vp(points: pd.DataFrame | None, width: int, height: int,
              tracks: pd.DataFrame | None = None) -> SceneGeometry:
    """The motion VP of a clip's feature tracks: one vote per vehicle of ``tracks`` when given, else per
    feature (:func:`motion_segments`, :func:`estimate_motion`)."""
    if points is None or not len(points):
        return no_evidence(width, height, "motion", "no feature tracks given")
    seg, vehicles = motion_segments(points, tracks)
    return estimate_motion(seg, width, height, vehicles if tracks is not None else None)


def trace_clip(path, tracks: pd.DataFrame | None = None, max_frames: int | None = None, stride: int = 1,
               tracer: FeatureTracer | None = None) -> pd.DataFrame:
    """Feature tracks (:meth:`FeatureTracer.points`) of a clip decoded on its own (the CLI, evaluations); the
    pipeline traces in its decode loop instead. ``tracks``: seed features only inside these vehicle boxes."""
    from topview.io.video import ClipReader

    tracer = tracer or FeatureTracer()
    boxes = vehicle_boxes_by_frame(tracks)
    with ClipReader(path) as reader:
        for f in reader.frames(max_frames=max_frames, stride=stride, strict=False):
            tracer.update(f.image_bgr, f.index, None if boxes is None else boxes.get(f.index, np.zeros((0, 4))))
    return tracer.points()


def vehicle_boxes_by_frame(tracks: pd.DataFrame | None) -> dict[int, np.ndarray] | None:
    """{frame: (N, 4) boxes} of the vehicles in a Tracks or Detections-like table; None without one."""
    if tracks is None:
        return None
    t = tracks[tracks["class"].isin(VEHICLES)] if "class" in tracks else tracks
    xy = t[["x1", "y1", "x2", "y2"]].to_numpy(float)
    frames = t["frame"].to_numpy()
    order = np.argsort(frames, kind="stable")
    uniq, start = np.unique(frames[order], return_index=True)
    return {int(f): b for f, b in zip(uniq, np.split(xy[order], start[1:]))}


def pool_motion(tracks_tables: list[pd.DataFrame], motion_tables: list[pd.DataFrame]) -> pd.DataFrame:
    """Feature tracks of several clips of one camera (one table per clip, beside its Tracks), with ids kept
    apart and frames offset exactly as :func:`topview.vp.tracks.pool_tracks` offsets those clips' tracks, so
    that each feature still meets its own clip's boxes."""
    out, id_offset, frame_offset = [], 0, 0
    for t, m in zip(tracks_tables, motion_tables):
        if t.empty:  # pool_tracks skips it, and its features could not be put on a vehicle
            continue
        if m is not None and len(m):
            out.append(m.assign(id=m["id"] + id_offset, frame=m["frame"] + frame_offset))
            id_offset += int(m["id"].max()) + 1
        frame_offset += int(t["frame"].max()) + 1
    return pd.concat(out, ignore_index=True) if out else FeatureTracer().points()
