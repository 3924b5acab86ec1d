"""What every tracker shares: a struct-of-arrays track store, the Kalman step, and the final table.

Tracks are held as numpy arrays (one row per live track) so prediction and gating are batched; the per-frame
loop is the only Python loop, as frames arrive one by one.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
import pandas as pd

from topview.classes import ROAD_USER_CLASSES
from topview.track import kalman
from topview.types import Detections

TENTATIVE, CONFIRMED, LOST = 0, 1, 2


class Tracker(Protocol):
    name: str

    def update(self, detections: Detections, frame: int, image_bgr: np.ndarray | None = None) -> None: ...

    def result(self, fps: float) -> pd.DataFrame: ...


class TrackStore:
    """Live tracks as parallel arrays, plus the log of every matched observation."""

    def __init__(self, feature_momentum: float = 0.9):
        self.uid = np.zeros(0, dtype=np.int64)
        self.mean = np.zeros((0, 8))
        self.cov = np.zeros((0, 8, 8))
        self.state = np.zeros(0, dtype=np.int64)
        self.hits = np.zeros(0, dtype=np.int64)
        self.misses = np.zeros(0, dtype=np.int64)  # frames since last matched
        self.cls = np.zeros(0, dtype=np.int64)  # the class of the last box matched
        self.feature: np.ndarray | None = None
        self.momentum = feature_momentum
        self._next_uid = 1
        self.confirmed_uids: set[int] = set()
        self._log: list[tuple[np.ndarray, ...]] = []

    def __len__(self) -> int:
        return len(self.uid)

    def boxes(self, index: np.ndarray | slice = slice(None)) -> np.ndarray:
        return kalman.xyah_to_xyxy(self.mean[index, :4])

    def predict(self) -> None:
        if len(self):
            # Keep the aspect/height velocity of a lost box from driving it negative.
            self.mean[self.state == LOST, 7] = 0
            self.mean, self.cov = kalman.predict(self.mean, self.cov)
            self.misses += 1

    def correct(self, rows: np.ndarray, dets: Detections, det_index: np.ndarray, frame: int,
                features: np.ndarray | None = None) -> None:
        """Update tracks ``rows`` with detections ``det_index`` and log the observations."""
        if not len(rows):
            return
        z = kalman.xyxy_to_xyah(dets.xyxy_px[det_index])
        self.mean[rows], self.cov[rows] = kalman.update(self.mean[rows], self.cov[rows], z)
        self.hits[rows] += 1
        self.misses[rows] = 0
        self.cls[rows] = dets.class_id[det_index]
        if features is not None and self.feature is not None:
            f = self.momentum * self.feature[rows] + (1 - self.momentum) * features[det_index]
            self.feature[rows] = f / np.maximum(np.linalg.norm(f, axis=1, keepdims=True), 1e-9)
        self._log_rows(rows, dets, det_index, frame)

    def spawn(self, dets: Detections, det_index: np.ndarray, frame: int, confirmed: bool,
              features: np.ndarray | None = None) -> None:
        n = len(det_index)
        if not n:
            return
        mean, cov = kalman.initiate(kalman.xyxy_to_xyah(dets.xyxy_px[det_index]))
        start = len(self)
        self.uid = np.concatenate([self.uid, np.arange(self._next_uid, self._next_uid + n)])
        self._next_uid += n
        self.mean = np.concatenate([self.mean, mean])
        self.cov = np.concatenate([self.cov, cov])
        self.state = np.concatenate([self.state, np.full(n, CONFIRMED if confirmed else TENTATIVE)])
        self.hits = np.concatenate([self.hits, np.ones(n, dtype=np.int64)])
        self.misses = np.concatenate([self.misses, np.zeros(n, dtype=np.int64)])
        self.cls = np.concatenate([self.cls, dets.class_id[det_index]])
        if features is not None:
            new = features[det_index]
            self.feature = new if self.feature is None or not len(self.feature) else np.concatenate([self.feature, new])
        rows = np.arange(start, start + n)
        self._log_rows(rows, dets, det_index, frame)

    def promote(self, min_hits: int) -> None:
        ready = (self.state == TENTATIVE) & (self.hits >= min_hits)
        self.state[ready] = CONFIRMED
        self.state[(self.state == LOST) & (self.misses == 0)] = CONFIRMED
        self.confirmed_uids.update(self.uid[self.state == CONFIRMED].tolist())

    def remove(self, drop: np.ndarray) -> None:
        keep = ~drop
        for name in ("uid", "mean", "cov", "state", "hits", "misses", "cls"):
            setattr(self, name, getattr(self, name)[keep])
        if self.feature is not None and len(self.feature):
            self.feature = self.feature[keep]

    def _log_rows(self, rows: np.ndarray, dets: Detections, det_index: np.ndarray, frame: int) -> None:
        self._log.append((np.full(len(rows), frame), self.uid[rows], dets.xyxy_px[det_index],
                          dets.score[det_index], dets.class_id[det_index]))

    def observations(self) -> pd.DataFrame:
        """The matched boxes of confirmed tracks: frame, uid, score, class_id, x1, y1, x2, y2."""
        if not self._log:
            return pd.DataFrame(columns=["frame", "uid", "score", "class_id", "x1", "y1", "x2", "y2"])
        frame, uid, xyxy, score, cls = (np.concatenate(p) for p in zip(*self._log))
        keep = np.isin(uid, np.fromiter(self.confirmed_uids, dtype=np.int64, count=len(self.confirmed_uids)))
        return pd.DataFrame({"frame": frame[keep], "uid": uid[keep], "score": score[keep], "class_id": cls[keep],
                             **{c: xyxy[keep, i] for i, c in enumerate(("x1", "y1", "x2", "y2"))}})

    def table(self, fps: float, max_gap: int = 0, observations: pd.DataFrame | None = None) -> pd.DataFrame:
        """Observations of confirmed tracks (or ``observations``, such a table), with 1-based public ids in order
        of first appearance and the class decided over the whole track (score-weighted vote)."""
        table = self.observations() if observations is None else observations
        if table.empty:
            return empty_tracks()
        return finalize_tracks(interpolate_gaps(table, max_gap), fps)


def interpolate_gaps(table: pd.DataFrame, max_gap: int) -> pd.DataFrame:
    """Fill the frames a track was lost for (up to ``max_gap``) by linear interpolation of its box.

    As ByteTrack's offline post-processing: a vehicle hidden behind a bus for ten frames was still there.
    Filled rows get ``interpolated=True`` and the lower of the two neighbouring scores.
    """
    table = table.sort_values(["uid", "frame"], kind="stable").reset_index(drop=True)
    table["interpolated"] = False
    if max_gap < 2 or len(table) < 2:
        return table
    uid, frame = table["uid"].to_numpy(), table["frame"].to_numpy()
    gap = np.diff(frame)
    fill = np.flatnonzero((uid[1:] == uid[:-1]) & (gap > 1) & (gap <= max_gap))
    if not len(fill):
        return table
    counts = gap[fill] - 1
    start = np.repeat(fill, counts)
    step = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts) + 1
    w = step / np.repeat(gap[fill], counts)
    cols = ["x1", "y1", "x2", "y2"]
    a, b = table.loc[start, cols].to_numpy(), table.loc[start + 1, cols].to_numpy()
    filled = pd.DataFrame(a + (b - a) * w[:, None], columns=cols)
    filled["frame"] = frame[start] + step
    filled["uid"] = uid[start]
    filled["score"] = np.minimum(table["score"].to_numpy()[start], table["score"].to_numpy()[start + 1])
    filled["class_id"] = table["class_id"].to_numpy()[start]
    filled["interpolated"] = True
    return pd.concat([table, filled[table.columns]], ignore_index=True)


def finalize_tracks(table: pd.DataFrame, fps: float) -> pd.DataFrame:
    """Public ids (1-based, by first frame) and the track-level class from a score-weighted vote."""
    if "interpolated" not in table:
        table = table.assign(interpolated=False)
    first = table.groupby("uid")["frame"].min().sort_values(kind="stable")
    public = pd.Series(np.arange(1, len(first) + 1), index=first.index)
    votes = table.groupby(["uid", "class_id"])["score"].sum().unstack(fill_value=0.0)
    track_class = pd.Series(votes.columns.to_numpy()[votes.to_numpy().argmax(1)], index=votes.index)
    out = pd.DataFrame({
        "frame": table["frame"].to_numpy(np.int64),
        "t_s": table["frame"].to_numpy() / fps,
        "track_id": public.loc[table["uid"]].to_numpy(np.int64),
        "class": np.asarray(ROAD_USER_CLASSES, dtype=object)[track_class.loc[table["uid"]].to_numpy()],
        "score": table["score"].to_numpy(float),
        "x1": table["x1"].to_numpy(float), "y1": table["y1"].to_numpy(float),
        "x2": table["x2"].to_numpy(float), "y2": table["y2"].to_numpy(float),
        "interpolated": table["interpolated"].to_numpy(bool),
    })
    out["class"] = out["class"].astype(str)
    return out.sort_values(["frame", "track_id"], kind="stable").reset_index(drop=True)


def empty_tracks() -> pd.DataFrame:
    return pd.DataFrame({"frame": pd.Series(dtype=np.int64), "t_s": pd.Series(dtype=float),
                         "track_id": pd.Series(dtype=np.int64), "class": pd.Series(dtype=str),
                         "score": pd.Series(dtype=float),
                         **{c: pd.Series(dtype=float) for c in ("x1", "y1", "x2", "y2")},
                         "interpolated": pd.Series(dtype=bool)})
