"""ByteTrack (Zhang et al. 2022): Kalman motion, then two-stage IoU association, high- then low-score boxes.

Low-score boxes never start a track, but they keep existing tracks alive through occlusion and blur, which is
where JamCam's small, far vehicles live.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from topview.classes import class_factors
from topview.track.base import CONFIRMED, LOST, TENTATIVE, TrackStore
from topview.track.extend import BOX, extend_tracks
from topview.track.matching import assign, containment, iou_matrix
from topview.types import Detections


#: a new person box more than this share inside a person track matched in the same frame (or the track's box inside
#: it) starts no track: it is a second box on someone already tracked. On the real 12-clip night it took the person
#: boxes overlapping another person's from 16.9% to 12.5% and the 2 m pair-instants from 6,153 to 4,874, for one of
#: 108 judged people (pipelines/evaluate_people.py); vehicles' MOTA unchanged (0.446)
SEED_INSIDE_MAX = {"person": 0.6}


class ByteTracker:
    """Args:
        high_score: boxes at or above this are first-stage candidates.
        low_score: boxes between this and ``high_score`` are used in the second stage only.
        new_track_score: a high box unmatched after both stages starts a track only at or above this.
        match_iou: minimum IoU for the first-stage match.
        second_match_iou: minimum IoU for the second (low-score) stage.
        max_age_frames: a lost track is kept this many frames for re-association.
        min_hits: matches before a new track is confirmed (its earlier boxes are then kept too).
        interpolate_gap_frames: fill gaps of up to this many frames in a track by interpolation (0: off).
        class_score_scale: class name -> factor a box's score is divided by before the thresholds above, e.g.
            ``{"person": 0.5}``: a person box at 0.2 counts as a 0.4 box would (people score lower than vehicles
            at JamCam's size); unnamed classes 1.
        seed_inside_max: class name -> the share of the smaller box inside a track of the class matched in the same
            frame above which a box of the class starts no track (default :data:`SEED_INSIDE_MAX`; ``{}``: off).
        extend_tracks: when the clip is done, follow each track that moved back before its first box and on after
            its last through the low-score boxes no track took (:mod:`topview.track.extend`; off by default).
    """

    name = "bytetrack"

    def __init__(self, high_score: float = 0.3, low_score: float = 0.05, new_track_score: float = 0.4,
                 match_iou: float = 0.2, second_match_iou: float = 0.5, max_age_frames: int = 60,
                 min_hits: int = 2, interpolate_gap_frames: int = 40, class_score_scale: dict | None = None,
                 seed_inside_max: dict | None = None, extend_tracks: bool = False, **_unused):
        if not 0 <= low_score <= high_score <= 1:
            raise ValueError(f"need 0 <= low_score ({low_score}) <= high_score ({high_score}) <= 1")
        self.high_score, self.low_score, self.new_track_score = high_score, low_score, new_track_score
        self.match_iou, self.second_match_iou = match_iou, second_match_iou
        self.max_age_frames, self.min_hits = max_age_frames, min_hits
        self.interpolate_gap_frames = interpolate_gap_frames
        self._scale = class_factors(class_score_scale)
        # 1 (a share never above it) for the classes not named
        self._seed_inside_max = class_factors(SEED_INSIDE_MAX if seed_inside_max is None else seed_inside_max)
        self.tracks = TrackStore()
        self._frames_seen = 0
        self.extend = extend_tracks
        self._boxes: list[Detections] = []  # every box at or above low_score, for the offline extension

    def update(self, detections: Detections, frame: int, image_bgr: np.ndarray | None = None) -> None:
        t = self.tracks
        t.predict()
        score = detections.score / self._scale[detections.class_id]  # what the thresholds compare
        high = np.flatnonzero(score >= self.high_score)
        low = np.flatnonzero((score >= self.low_score) & (score < self.high_score))
        if self.extend:
            kept = detections[score >= self.low_score]
            self._boxes.append(Detections(np.full(len(kept), frame), kept.xyxy_px, kept.score, kept.class_id))

        # Stage 1: confirmed and lost tracks against high-score boxes.
        pool = np.flatnonzero(t.state != TENTATIVE)
        cost = 1 - iou_matrix(t.boxes(pool), detections.xyxy_px[high])
        m1, un_tracks, un_high = assign(cost, 1 - self.match_iou)
        t.correct(pool[m1[:, 0]], detections, high[m1[:, 1]], frame)

        # Stage 2: still-unmatched tracks that were tracked last frame, against low-score boxes.
        rest = pool[un_tracks]
        rest = rest[t.state[rest] == CONFIRMED]
        cost = 1 - iou_matrix(t.boxes(rest), detections.xyxy_px[low])
        m2, _, _ = assign(cost, 1 - self.second_match_iou)
        t.correct(rest[m2[:, 0]], detections, low[m2[:, 1]], frame)

        # Stage 3: tentative tracks against the high boxes left over.
        left_high = high[un_high]
        tentative = np.flatnonzero(t.state == TENTATIVE)
        cost = 1 - iou_matrix(t.boxes(tentative), detections.xyxy_px[left_high])
        m3, _, un_new = assign(cost, 0.7)
        t.correct(tentative[m3[:, 0]], detections, left_high[m3[:, 1]], frame)

        matched_now = t.misses == 0
        t.state[(t.state == CONFIRMED) & ~matched_now] = LOST
        drop = ((t.state == TENTATIVE) & ~matched_now) | ((t.state == LOST) & (t.misses > self.max_age_frames))
        t.promote(self.min_hits)
        t.remove(drop)

        seeds = left_high[un_new]
        seeds = seeds[score[seeds] >= self.new_track_score]
        if len(seeds) and (self._seed_inside_max < 1).any():
            seeds = seeds[~self._inside_a_matched_track(detections, seeds)]
        # Tracks born on the first frame are confirmed at once (nothing earlier could have confirmed them).
        t.spawn(detections, seeds, frame, confirmed=self._frames_seen == 0)
        t.promote(self.min_hits)
        self._frames_seen += 1

    def _inside_a_matched_track(self, detections: Detections, seeds: np.ndarray) -> np.ndarray:
        """Which seed boxes share more than their class's ``seed_inside_max`` of the smaller box with a track of
        their class matched this frame: a second box on a road user already tracked."""
        t = self.tracks
        live = np.flatnonzero(t.misses == 0)
        if not len(live):
            return np.zeros(len(seeds), bool)
        share = containment(detections.xyxy_px[seeds][:, None], t.boxes(live)[None])
        same = detections.class_id[seeds][:, None] == t.cls[live][None, :]
        return ((share > self._seed_inside_max[detections.class_id[seeds]][:, None]) & same).any(axis=1)

    def result(self, fps: float) -> pd.DataFrame:
        obs = self.tracks.observations()
        if self.extend and len(obs) and self._boxes:
            seen = Detections.concatenate(self._boxes)
            boxes = pd.DataFrame({"frame": seen.frame, "score": seen.score, "class_id": seen.class_id,
                                  **{c: seen.xyxy_px[:, i] for i, c in enumerate(BOX)}})
            # the boxes no confirmed track holds (the same box in the same frame)
            held = boxes.merge(obs[["frame", *BOX]].drop_duplicates(), on=["frame", *BOX], how="left", indicator=True)
            free = boxes[(held["_merge"] == "left_only").to_numpy()]
            new = extend_tracks(obs, free, min_iou=self.second_match_iou)
            obs = pd.concat([obs, new[obs.columns]], ignore_index=True)
        return self.tracks.table(fps, max_gap=self.interpolate_gap_frames, observations=obs)
