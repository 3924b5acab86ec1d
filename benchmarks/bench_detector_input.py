"""Milliseconds a frame of YOLOX on the whole square input (the export's, or an ``input_size``) against only the rows
a frame fills at that scale plus a margin of letterbox grey (``detector.fit_input``: a 1080p frame; JamCam's
352x288 keeps the whole square), and JamCam at ``input_size`` 352, its own scale, in interleaved
rounds on the same frames (the median round is printed: this machine is noisy), with how far the boxes moved from
the square's.

    python benchmarks/bench_detector_input.py [--frames 64] [--rounds 5]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import cv2
import numpy as np
import pandas as pd

from topview.detect import make_detector
from topview.io.video import ClipReader, batched
from topview.track.matching import iou_matrix

ROOT = Path(__file__).resolve().parent.parent
CLIP = ROOT.parent / "shared/data/jamcam_labelled/videos/2019-06-28_13-02-35.503167_00001.03601.mp4"
STILL = ROOT.parent / "shared/data/brnocompspeed/dataset/session0_center/screen.png"


def detect_all(det, frames: list[np.ndarray], batch: int) -> tuple[float, object]:
    t0 = time.perf_counter()
    parts = [det.detect(b, list(range(i * batch, i * batch + len(b))))
             for i, b in enumerate(batched(iter(frames), batch))]
    return time.perf_counter() - t0, parts


def agreement(square, fitted) -> float:
    """Median IoU of each confident (>= 0.3) box of the square run with its best match in the fitted run."""
    best = []
    for a, b in zip(square, fitted):
        for f in np.unique(a.frame):
            x = a.for_frame(f)
            x = x[x.score >= 0.3]
            y = b.for_frame(f)
            if len(x):
                best.append(iou_matrix(x.xyxy_px, y.xyxy_px).max(1) if len(y) else np.zeros(len(x)))
    return float(np.median(np.concatenate(best))) if best else float("nan")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=64)
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args()
    with ClipReader(CLIP) as reader:
        jamcam = [f.image_bgr for f in reader.frames(max_frames=args.frames)]
    still = cv2.imread(str(STILL))
    fit = {"fit_input": True}
    cases = [("JamCam 352x288, batch 8", jamcam, 8,
              {"416 export, whole square (default)": {}, "input_size 352 (own scale)": {"input_size": (352, 352)}}),
             ("BrnoCompSpeed 1920x1080, batch 1", [still] * 4, 1,
              {"416 export, whole square (default)": {}, "416 export, fit_input": fit,
               "960, whole square": {"input_size": (960, 960)}, "960, fit_input": fit | {"input_size": (960, 960)}})]
    rows = []
    for name, frames, batch, configs in cases:
        dets = {label: make_detector("yolox_nano", score_threshold=0.1, **kw) for label, kw in configs.items()}
        for d in dets.values():
            d.detect(frames[:1], [0])  # warm-up, and a fitted session is made
        seconds, boxes = {k: [] for k in dets}, {}
        for _ in range(args.rounds):
            for label, d in dets.items():
                s, boxes[label] = detect_all(d, frames, batch)
                seconds[label].append(s)
        for label, d in dets.items():
            base = label if "square" in label else next(k for k in dets if "square" in k and
                                                         ("960" in k) == ("960" in label))
            ms = 1e3 * np.median(seconds[label]) / len(frames)
            rows.append({"frames": name, "detector": label, "input": "x".join(map(str, d.input_hw[::-1])),
                         "ms/frame": ms, "ratio": ms / (1e3 * np.median(seconds[base]) / len(frames)),
                         "median IoU with the square's confident boxes": agreement(boxes[base], boxes[label])})
    with pd.option_context("display.width", 200, "display.float_format", "{:.3f}".format):
        print(pd.DataFrame(rows).to_string(index=False))


if __name__ == "__main__":
    main()
