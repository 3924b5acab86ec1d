"""DeepSORT (Wojke et al. 2017): Kalman motion gated by Mahalanobis distance, matched by appearance.

Appearance is a cosine distance between MobileNetV2 (ImageNet) crop embeddings, kept per track as an
exponential moving average (as StrongSORT does, instead of a gallery); boxes left over are matched by IoU.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pandas as pd

from topview.track import kalman
from topview.track.base import CONFIRMED, LOST, TENTATIVE, TrackStore
from topview.track.matching import assign, iou_matrix
from topview.types import Detections


class DeepSortTracker:
    """Args:
        embedder: callable ``(image_bgr, xyxy) -> (N, D)`` unit-norm features.
        min_score: detections below this are ignored (DeepSORT has a single threshold).
        max_cosine: largest appearance distance accepted for a match.
        match_iou: minimum IoU for the second, IoU-only stage.
        max_age_frames: frames a track survives without a match.
        min_hits: matches before a track is confirmed (DeepSORT's n_init).
        motion_weight: weight of the (normalised) Mahalanobis distance in the appearance-stage cost.
        interpolate_gap_frames: fill gaps of up to this many frames in a track by interpolation (0: off).
    """

    name = "deepsort"

    def __init__(self, embedder: Callable[[np.ndarray, np.ndarray], np.ndarray], min_score: float = 0.4,
                 max_cosine: float = 0.2, match_iou: float = 0.3, max_age_frames: int = 60, min_hits: int = 2,
                 motion_weight: float = 0.02, interpolate_gap_frames: int = 40, **_unused):
        self.embed = embedder
        self.min_score, self.max_cosine, self.match_iou = min_score, max_cosine, match_iou
        self.max_age_frames, self.min_hits, self.motion_weight = max_age_frames, min_hits, motion_weight
        self.interpolate_gap_frames = interpolate_gap_frames
        self.tracks = TrackStore(feature_momentum=0.9)
        self._frames_seen = 0

    def update(self, detections: Detections, frame: int, image_bgr: np.ndarray | None = None) -> None:
        if image_bgr is None:
            raise ValueError("DeepSORT needs the frame image to embed detection crops")
        t = self.tracks
        t.predict()
        dets = detections[detections.score >= self.min_score]
        features = self.embed(image_bgr, dets.xyxy_px) if len(dets) else None

        # Stage 1: confirmed (and lost) tracks by appearance, gated by motion.
        pool = np.flatnonzero(t.state != TENTATIVE)
        all_det = np.arange(len(dets))
        if len(pool) and len(dets):
            cos = 1 - t.feature[pool] @ features.T
            maha = kalman.gating_distance(t.mean[pool], t.cov[pool], kalman.xyxy_to_xyah(dets.xyxy_px))
            cost = (1 - self.motion_weight) * cos + self.motion_weight * maha / kalman.CHI2_95_4DOF
            cost[(maha > kalman.CHI2_95_4DOF) | (cos > self.max_cosine)] = np.inf
            cost = np.where(np.isfinite(cost), cost, 1e6)
            m1, un_pool, un_det = assign(cost, self.max_cosine)
        else:
            m1, un_pool, un_det = np.zeros((0, 2), dtype=np.int64), np.arange(len(pool)), all_det
        t.correct(pool[m1[:, 0]], dets, m1[:, 1], frame, features)

        # Stage 2: tentative tracks and tracks seen last frame, by IoU.
        rest = pool[un_pool]
        cand = np.concatenate([np.flatnonzero(t.state == TENTATIVE), rest[t.misses[rest] == 1]])
        cost = 1 - iou_matrix(t.boxes(cand), dets.xyxy_px[un_det])
        m2, _, un_new = assign(cost, 1 - self.match_iou)
        t.correct(cand[m2[:, 0]], dets, un_det[m2[:, 1]], frame, features)

        matched_now = t.misses == 0
        t.state[(t.state == CONFIRMED) & ~matched_now] = LOST
        drop = ((t.state == TENTATIVE) & ~matched_now) | ((t.state == LOST) & (t.misses > self.max_age_frames))
        t.promote(self.min_hits)
        t.remove(drop)
        t.spawn(dets, un_det[un_new], frame, confirmed=self._frames_seen == 0, features=features)
        t.promote(self.min_hits)
        self._frames_seen += 1

    def result(self, fps: float) -> pd.DataFrame:
        return self.tracks.table(fps, max_gap=self.interpolate_gap_frames)
