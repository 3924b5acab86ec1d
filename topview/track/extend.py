"""Offline track extension (``tracker.extend_tracks``, off by default): a batch run sees the whole clip, so a track
can be followed back before the frame that started it, and on after the frame it was lost, through the low-score
boxes no track took. ByteTrack starts a track only from a confident box and follows it through low-score boxes
only while it is tracked.

Measured on 2026-12-24 (``pipelines/evaluate_tracking.py``, ``pipelines/evaluate_people.py``), it gains little:
vehicles MOTA 0.446 -> 0.445, IDF1 0.651 -> 0.658, HOTA 0.478 -> 0.486 (FN 2,940 -> 2,820, FP 681 -> 808);
judged people found 51 -> 52 of 108 (most people the tracks miss never make a track: standing, or never boxed
at 0.4). Extending every track, not only those that moved, took MOTA to 0.389 (a road sign boxed as a car ran
the whole clip) and people to 56 of 108 at a precision of 0.75-0.95 instead of 0.81-0.97.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from topview.track.matching import assign, iou_matrix

BOX = ["x1", "y1", "x2", "y2"]


def extend_tracks(obs: pd.DataFrame, candidates: pd.DataFrame, min_iou: float = 0.5, max_miss: int = 1,
                  velocity_obs: int = 5, min_travel_heights: float = 1.0) -> pd.DataFrame:
    """New observations for the tracks of ``obs`` (frame, uid, score, class_id, x1, y1, x2, y2), taken from
    ``candidates`` (the same columns less uid: boxes no track used), backward from each track's first frame and
    forward from its last.

    Frame by frame (over the frames the tracker saw, those of ``candidates``' and ``obs``' frames), each reaching
    track's box is moved by its velocity at that end (over its ``velocity_obs`` end observations) and matched one to
    one to the frame's candidates of its class at IoU >= ``min_iou``; a track stops after ``max_miss`` frames
    in a row with no match. A candidate is taken once. Only tracks that moved (:func:`moved_tracks`) are
    extended."""
    if obs.empty or candidates.empty:
        return obs.iloc[:0]
    if min_travel_heights > 0:
        obs = obs[obs["uid"].isin(moved_tracks(obs, min_travel_heights))]
        if obs.empty:
            return obs
    frames = np.union1d(obs["frame"].unique(), candidates["frame"].unique())
    free = candidates.reset_index(drop=True)
    taken = np.zeros(len(free), bool)
    by_frame = {f: idx.to_numpy() for f, idx in free.groupby("frame").groups.items()}
    parts = []
    for backward in (True, False):
        parts.append(_one_way(obs, free, taken, by_frame, frames, backward, min_iou, max_miss, velocity_obs))
    return pd.concat(parts, ignore_index=True)


def moved_tracks(obs: pd.DataFrame, min_travel_heights: float) -> np.ndarray:
    """The uids of tracks whose box centre moved at least ``min_travel_heights`` of their median box height from
    first to last frame. Extended, a static false track (a road sign boxed as a car at 0.2-0.3 all clip long, as
    on 03601) would run the whole clip."""
    pts = obs.assign(cx=(obs["x1"] + obs["x2"]) / 2, cy=(obs["y1"] + obs["y2"]) / 2,
                     h=obs["y2"] - obs["y1"]).sort_values("frame", kind="stable").groupby("uid")
    travel = np.hypot(pts["cx"].last() - pts["cx"].first(), pts["cy"].last() - pts["cy"].first())
    return travel[travel >= min_travel_heights * pts["h"].median()].index.to_numpy()


def _one_way(obs, free, taken, by_frame, frames, backward, min_iou, max_miss, velocity_obs):
    """One direction of :func:`extend_tracks`: its new rows; marks the candidates they took in ``taken``."""
    ordered = obs.sort_values(["uid", "frame"], ascending=[True, backward], kind="stable")  # the end first
    ends = ordered.groupby("uid", sort=True)
    head = ends.head(velocity_obs)
    first, last = head.groupby("uid").first(), head.groupby("uid").last()
    span = (first["frame"] - last["frame"]).to_numpy(float)  # frames from the inner observation to the end one
    velocity = np.where(span[:, None] != 0, (first[BOX].to_numpy() - last[BOX].to_numpy())
                        / np.where(span == 0, 1, span)[:, None], 0.0)  # the box's change per frame
    uid = first.index.to_numpy()
    box = first[BOX].to_numpy(float).copy()
    at = first["frame"].to_numpy().copy()
    cls = first["class_id"].to_numpy()
    misses = np.zeros(len(uid), int)
    alive = np.ones(len(uid), bool)
    free_box, free_cls = free[BOX].to_numpy(float), free["class_id"].to_numpy()
    rows = []
    for f in (frames[::-1] if backward else frames):
        reach = alive & ((at > f) if backward else (at < f))
        if not reach.any():
            continue
        idx = np.flatnonzero(reach)
        cand = by_frame.get(f, np.zeros(0, int))
        cand = cand[~taken[cand]] if len(cand) else cand
        if len(cand):
            predicted = box[idx] + velocity[idx] * (f - at[idx])[:, None]
            iou = iou_matrix(predicted, free_box[cand])
            iou[cls[idx][:, None] != free_cls[cand][None, :]] = 0.0
            matches, _, _ = assign(1 - iou, 1 - min_iou)
        else:
            matches = np.zeros((0, 2), int)
        hit, took = idx[matches[:, 0]], cand[matches[:, 1]]
        if len(hit):
            taken[took] = True
            rows.append((took, uid[hit]))
            box[hit] = free_box[took]
            at[hit] = f
            misses[hit] = 0
        missed = np.setdiff1d(idx, hit)
        misses[missed] += 1
        alive[missed[misses[missed] > max_miss]] = False
    took = np.concatenate([r[0] for r in rows]) if rows else np.zeros(0, int)
    new = free.iloc[took].assign(uid=np.concatenate([r[1] for r in rows]) if rows else np.zeros(0, np.int64))
    return new.reset_index(drop=True)
