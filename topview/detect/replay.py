"""Replay boxes from a MOT file as detections: evaluation on ground-truth boxes, with optional corruption.

Noise, misses and false positives are drawn from a seeded generator, so a run is reproducible.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from topview.classes import ANNOTATION_TYPE_TO_CLASS, CLASS_ID
from topview.io.mot import read_mot
from topview.types import Detections


_OPTIONS = {"noise": ("box_noise", float), "miss": ("miss_rate", float), "fp": ("false_positive_rate", float),
            "seed": ("seed", int), "class": ("default_class", str)}


def for_clip(spec: str, clip: Path | str) -> str:
    """``replay:auto...`` means the clip's own ground truth, ``<clip stem>.gt.txt`` beside it."""
    if spec.startswith("replay:auto"):
        return "replay:" + str(Path(clip).with_suffix(".gt.txt")) + spec[len("replay:auto"):]
    return spec


def parse_replay_spec(spec: str) -> tuple[Path, dict]:
    """``replay:FILE?noise=0.03&miss=0.1&fp=0.5&seed=1`` -> (FILE, ReplayDetector keywords)."""
    body = spec.split(":", 1)[1]
    path, _, query = body.partition("?")
    options = {}
    for item in filter(None, query.split("&")):
        key, _, value = item.partition("=")
        if key not in _OPTIONS:
            raise ValueError(f"{spec}: unknown replay option {key!r}; known: {', '.join(_OPTIONS)}")
        name, cast = _OPTIONS[key]
        try:
            options[name] = cast(value)
        except ValueError:
            raise ValueError(f"{spec}: replay option {key}={value!r} is not a {cast.__name__}") from None
    return Path(path), options


class ReplayDetector:
    """Detections read from a MOT file (``frame,id,x,y,w,h,score,...``).

    Args:
        mot_path: the MOT file; a sibling ``<stem>_attrs.csv`` with a ``type`` column gives classes.
        box_noise: std of box-corner jitter as a fraction of box size.
        miss_rate: probability that a box is dropped.
        false_positive_rate: mean number of spurious boxes per frame.
        default_class: class for boxes without a known type.
        seed: random seed for the corruption.
    """

    def __init__(self, mot_path: Path | str, box_noise: float = 0.0, miss_rate: float = 0.0,
                 false_positive_rate: float = 0.0, default_class: str = "car", seed: int = 0, **_ignored):
        self.mot_path = Path(mot_path)
        self.name = f"replay:{self.mot_path.name}"
        self.box_noise, self.miss_rate, self.false_positive_rate = box_noise, miss_rate, false_positive_rate
        self.batch_size = 32
        self._rng = np.random.default_rng(seed)
        table = read_mot(self.mot_path)
        class_id = np.full(len(table), CLASS_ID[default_class], dtype=np.int64)
        attrs = self.mot_path.with_name(self.mot_path.stem + "_attrs.csv")
        if attrs.exists() and len(table):
            import pandas as pd

            types = pd.read_csv(attrs)
            if len(types) == len(table) and "type" in types:
                mapped = types["type"].map(lambda t: CLASS_ID.get(ANNOTATION_TYPE_TO_CLASS.get(str(t), str(t)), -1))
                class_id = np.where(mapped.to_numpy() >= 0, mapped.to_numpy(), class_id)
        score = table["score"].to_numpy()
        score = np.where((score > 0) & (score <= 1), score, 1.0)
        self._all = Detections(table["frame"].to_numpy(), table[["x1", "y1", "x2", "y2"]].to_numpy(), score,
                               class_id)
        order = np.argsort(self._all.frame, kind="stable")
        self._all = self._all[order]
        self._starts = np.searchsorted(self._all.frame, np.arange(self._all.frame.max() + 2 if len(order) else 1))

    def detect(self, images_bgr: Sequence[np.ndarray], frame_indices: Sequence[int]) -> Detections:
        parts = []
        for image, f in zip(images_bgr, frame_indices):
            if f + 1 < len(self._starts):
                dets = self._all[self._starts[f]:self._starts[f + 1]]
            else:
                dets = Detections.empty()
            parts.append(self._corrupt(dets, f, image.shape[1], image.shape[0]))
        return Detections.concatenate(parts)

    def _corrupt(self, dets: Detections, frame: int, width: int, height: int) -> Detections:
        rng = self._rng
        if self.miss_rate > 0 and len(dets):
            dets = dets[rng.random(len(dets)) >= self.miss_rate]
        if self.box_noise > 0 and len(dets):
            wh = dets.xyxy_px[:, 2:] - dets.xyxy_px[:, :2]
            jitter = rng.normal(0, self.box_noise, (len(dets), 4)) * np.tile(wh, 2)
            dets = Detections(dets.frame, dets.xyxy_px + jitter, dets.score, dets.class_id)
        if self.false_positive_rate > 0:
            n = rng.poisson(self.false_positive_rate)
            if n:
                size = rng.uniform(10, 60, (n, 2))
                x1y1 = rng.uniform(0, 1, (n, 2)) * ([width, height] - size)
                fp = Detections(np.full(n, frame), np.column_stack([x1y1, x1y1 + size]), rng.uniform(0.1, 0.6, n),
                                np.full(n, CLASS_ID["car"]))
                dets = Detections.concatenate([dets, fp])
        return dets
