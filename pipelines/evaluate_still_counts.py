"""Road users found on the one hand-counted JamCam still (``stills/test_detector_data``: about 10 people, 11 cars
and 1 bus, counted roughly by its publisher) by each detector, at a few input sizes and at the two scores that
matter: the detector's floor (0.1, what ByteTrack may continue a track with) and the tracker's high score (0.3,
what starts a track and what a still's calibration counts).

The labelled JamCam clips annotate vehicles only, so this still is the one check of how many *people* the
detectors see at JamCam's 352 x 288, which is what the 2-metre proximity counts are made of. One still and a
rough count: read the people's row as an order of magnitude, not a recall.

    python pipelines/evaluate_still_counts.py [--manifest data_manifest.yaml]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import cv2
import numpy as np
import pandas as pd

from topview.classes import ROAD_USER_CLASSES
from topview.detect import make_detector
from topview.io.manifest import load_manifest

HERE = Path(__file__).resolve().parent
STILL = HERE.parent.parent / "shared/data/stills/test_detector_data/TfL_20200315_1300_00001.01251.jpg"
#: the publisher's rough hand count of that still
HAND_COUNT = {"person": 10, "car": 11, "bus": 1}
#: (model, input size or None for the export's own); YOLOX is fully convolutional, the others are fixed
SETUPS = [("yolox_nano", None), ("yolox_nano", (576, 480)), ("yolox_nano", (704, 576)), ("yolov8n_int8", None),
          ("fastestdet", None)]


def counts(image: np.ndarray, manifest, model: str, input_size, scores=(0.1, 0.3)) -> list[dict]:
    """One row per score floor: the road users of each class the detector finds on ``image``, and its time."""
    detector = make_detector(model, manifest, score_threshold=min(scores),
                             **({"input_size": input_size} if input_size else {}))
    detector.detect([image], [0])  # warm-up
    t0 = time.perf_counter()
    found = detector.detect([image], [0])
    ms = 1e3 * (time.perf_counter() - t0)
    classes = np.asarray(ROAD_USER_CLASSES)[found.class_id]
    size = "export" if input_size is None else f"{input_size[0]}x{input_size[1]}"
    return [{"detector": model, "input": size, "score >=": s, "ms": ms}
            | {c: int(((classes == c) & (found.score >= s)).sum()) for c in ROAD_USER_CLASSES} for s in scores]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--manifest", type=Path, default=HERE.parent / "data_manifest.yaml")
    args = ap.parse_args()
    image = cv2.imread(str(STILL))
    if image is None:
        raise SystemExit(f"{STILL}: not found or not an image (needs ../shared/data)")
    manifest = load_manifest(args.manifest)
    rows = [{"detector": "hand count (rough)", "input": "", "score >=": np.nan, "ms": np.nan} | HAND_COUNT]
    for model, size in SETUPS:
        rows += counts(image, manifest, model, size)
    table = pd.DataFrame(rows).fillna({c: 0 for c in ROAD_USER_CLASSES}).astype({c: int for c in ROAD_USER_CLASSES})
    cols = ["detector", "input", "score >=", "person", "car", "bus", "truck", "bicycle", "motorcycle", "ms"]
    print(f"{STILL.name} ({image.shape[1]}x{image.shape[0]}): road users found, against the hand count")
    with pd.option_context("display.width", 200, "display.float_format", "{:.1f}".format):
        print(table[cols].to_string(index=False))


if __name__ == "__main__":
    main()
