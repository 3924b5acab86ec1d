"""Milliseconds a frame of YOLOX on the whole square input it was exported at against only the rows a frame fills
(``OnnxDetector(fit_input=...)``), in interleaved rounds on the same frames (the median round is printed: this
machine is noisy), and how far the boxes moved.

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
    cases = [("JamCam 352x288, 416 export, batch 8", jamcam, {}, 8),
             ("BrnoCompSpeed 1920x1080, input_size 960, batch 1", [still] * 4, {"input_size": (960, 960)}, 1)]
    rows = []
    for name, frames, size, batch in cases:
        dets = {fit: make_detector("yolox_nano", score_threshold=0.1, fit_input=fit, **size) for fit in (False, True)}
        for d in dets.values():
            d.detect(frames[:1], [0])  # warm-up, and the fitted session is made
        seconds, boxes = {False: [], True: []}, {}
        for _ in range(args.rounds):
            for fit, d in dets.items():
                s, boxes[fit] = detect_all(d, frames, batch)
                seconds[fit].append(s)
        ms = {fit: 1e3 * np.median(v) / len(frames) for fit, v in seconds.items()}
        rows.append({"frames": name, "square input": "x".join(map(str, dets[False].input_hw[::-1])),
                     "fitted input": "x".join(map(str, dets[True].input_hw[::-1])),
                     "square ms/frame": ms[False], "fitted ms/frame": ms[True], "ratio": ms[True] / ms[False],
                     "median IoU of confident boxes": agreement(boxes[False], boxes[True])})
    with pd.option_context("display.width", 200, "display.float_format", "{:.3f}".format):
        print(pd.DataFrame(rows).to_string(index=False))


if __name__ == "__main__":
    main()
