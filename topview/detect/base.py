"""The detector protocol, class-wise NMS, and the name registry."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import cv2
import numpy as np

from topview.types import Detections


class Detector(Protocol):
    """Anything that turns a batch of BGR frames (with their 0-based indices) into detections."""

    name: str

    def detect(self, images_bgr: Sequence[np.ndarray], frame_indices: Sequence[int]) -> Detections: ...


def nms_per_class(xyxy: np.ndarray, score: np.ndarray, class_id: np.ndarray, score_threshold: float,
                  iou_threshold: float) -> np.ndarray:
    """Indices kept by class-wise non-maximum suppression (OpenCV's batched NMS, one C++ call)."""
    if len(xyxy) == 0:
        return np.zeros(0, dtype=np.int64)
    xywh = np.column_stack([xyxy[:, :2], xyxy[:, 2:] - xyxy[:, :2]])
    keep = cv2.dnn.NMSBoxesBatched(xywh.tolist(), score.astype(float).tolist(), class_id.astype(int).tolist(),
                                   float(score_threshold), float(iou_threshold))
    return np.asarray(keep, dtype=np.int64).reshape(-1)


def make_detector(spec: str, manifest=None, **overrides) -> Detector:
    """Build a detector from a spec string.

    ``replay:FILE`` replays boxes from a MOT file (``replay:FILE?noise=0.03&miss=0.1&fp=0.5&seed=1`` corrupts
    them: box jitter as a share of box size, miss rate, false positives per frame); anything else names an ONNX model (manifest name, file name or
    path). Score/NMS thresholds and batch size come from the manifest's ``detector`` section unless overridden.
    """
    if spec.startswith("replay:"):
        from topview.detect.replay import ReplayDetector, parse_replay_spec

        path, options = parse_replay_spec(spec)
        return ReplayDetector(path, **{**options, **overrides})
    from topview.detect.onnx_detector import OnnxDetector
    from topview.io.models import resolve_model

    settings = manifest.detector if manifest is not None else None
    path, entry = resolve_model(spec, models=manifest.models if manifest is not None else None)
    kwargs = {}
    if settings is not None:
        kwargs = dict(score_threshold=settings.score_threshold, nms_iou=settings.nms_iou,
                      batch_size=settings.batch_size, fit_input=settings.fit_input)
        if settings.input_size is not None:
            kwargs["input_size"] = (settings.input_size, settings.input_size)
    kwargs.update(overrides)
    return OnnxDetector(path, kind=entry.kind, **kwargs)
