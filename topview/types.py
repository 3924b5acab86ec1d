"""Plain columnar data passed between stages (see DESIGN.md)."""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class ClipInfo:
    """What we know about a clip before decoding it."""

    path: Path
    camera_id: str | None
    fps: float
    width: int
    height: int
    frame_count: int
    start_time_utc: datetime | None = None


@dataclass
class Detections:
    """N boxes, columnar. ``frame`` is 0-based; ``class_id`` indexes ROAD_USER_CLASSES."""

    frame: np.ndarray  # (N,) int64
    xyxy_px: np.ndarray  # (N, 4) float64
    score: np.ndarray  # (N,) float64
    class_id: np.ndarray  # (N,) int64

    def __post_init__(self) -> None:
        self.frame = np.asarray(self.frame, dtype=np.int64).reshape(-1)
        self.xyxy_px = np.asarray(self.xyxy_px, dtype=np.float64).reshape(-1, 4)
        self.score = np.asarray(self.score, dtype=np.float64).reshape(-1)
        self.class_id = np.asarray(self.class_id, dtype=np.int64).reshape(-1)
        n = len(self.xyxy_px)
        for name in ("frame", "score", "class_id"):
            if len(getattr(self, name)) != n:
                raise ValueError(
                    f"Detections.{name} has length {len(getattr(self, name))}, expected {n} (one per box)"
                )

    def __len__(self) -> int:
        return len(self.xyxy_px)

    def __getitem__(self, index) -> "Detections":
        return Detections(self.frame[index], self.xyxy_px[index], self.score[index], self.class_id[index])

    @classmethod
    def empty(cls) -> "Detections":
        return cls(np.zeros(0), np.zeros((0, 4)), np.zeros(0), np.zeros(0))

    @classmethod
    def concatenate(cls, parts: list["Detections"]) -> "Detections":
        if not parts:
            return cls.empty()
        return cls(
            np.concatenate([p.frame for p in parts]),
            np.concatenate([p.xyxy_px for p in parts]),
            np.concatenate([p.score for p in parts]),
            np.concatenate([p.class_id for p in parts]),
        )

    def for_frame(self, frame: int) -> "Detections":
        return self[self.frame == frame]


#: Columns of the Tracks DataFrame, one row per observation (frame 0-based inside).
TRACK_COLUMNS = ["frame", "t_s", "track_id", "class", "score", "x1", "y1", "x2", "y2"]
