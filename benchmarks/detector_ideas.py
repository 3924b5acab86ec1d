"""What raises vehicle AP50 on JamCam's small, far vehicles? One row per idea, on the labelled clips.

    python benchmarks/detector_ideas.py [--every 1]

Ideas: YOLOX-Nano at its exported 416 input; larger inputs (the model is fully convolutional); YOLOv8n; FastestDet;
YOLOX + YOLOv8n fused (boxes pooled, then NMS); horizontal-flip test-time augmentation; and the tracker's output
(ByteTrack keeps low-score boxes that continue a track and interpolates gaps), scored by the track's mean score.
AP50 is class-agnostic over vehicles, every annotated box, the clips with annotations pooled.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import pandas as pd

from topview.classes import VEHICLE_CLASS_IDS
from topview.detect import make_detector
from topview.detect.base import nms_per_class
from topview.evaluation.detection import average_precision
from topview.io.mot import read_mot
from topview.io.video import ClipReader, batched
from topview.track import make_tracker
from topview.types import Detections

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT.parent / "shared/data/jamcam_labelled"


def run_detector(det, frames, flip=False):
    parts, t0 = [], time.perf_counter()
    for batch in batched(iter(frames), 8):
        images = [f[1] for f in batch]
        d = det.detect(images, [f[0] for f in batch])
        if flip:
            w = images[0].shape[1]
            m = det.detect([im[:, ::-1].copy() for im in images], [f[0] for f in batch])
            m.xyxy_px[:, [0, 2]] = w - m.xyxy_px[:, [2, 0]]
            d = fuse([d, m], det.nms_iou)
        parts.append(d)
    return Detections.concatenate(parts), time.perf_counter() - t0


def fuse(parts, iou):
    """Pool boxes from several sources and suppress duplicates per frame (class-agnostic for vehicles)."""
    d = Detections.concatenate(parts)
    keep = []
    for f in np.unique(d.frame):
        idx = np.flatnonzero(d.frame == f)
        k = nms_per_class(d.xyxy_px[idx], d.score[idx], np.zeros(len(idx)), 0.0, iou)
        keep.append(idx[k])
    return d[np.concatenate(keep)] if keep else d


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--every", type=int, default=1, help="evaluate every Nth frame")
    args = ap.parse_args()
    clips = []
    for video in sorted((DATA / "videos").glob("*.mp4")):
        gt = read_mot(DATA / "mot_gt" / f"{video.stem}.txt")
        if gt.empty:
            continue  # unannotated clip
        with ClipReader(video) as reader:
            frames = [(f.index, f.image_bgr) for f in reader.frames()]
        clips.append((video, gt, frames))
    ideas = {
        "yolox_nano 416, class-wise NMS": lambda: make_detector("yolox_nano", score_threshold=0.01,
                                                                merge_vehicle_classes=False),
        "yolox_nano 416 (exported)": lambda: make_detector("yolox_nano", score_threshold=0.01),
        "yolox_nano 512x416": lambda: make_detector("yolox_nano", score_threshold=0.01, input_size=(512, 416)),
        "yolox_nano 576x480": lambda: make_detector("yolox_nano", score_threshold=0.01, input_size=(576, 480)),
        "yolox_nano 704x576 (2x)": lambda: make_detector("yolox_nano", score_threshold=0.01, input_size=(704, 576)),
        "yolov8n_int8 640": lambda: make_detector("yolov8n_int8", score_threshold=0.01),
        "fastestdet 352": lambda: make_detector("fastestdet", score_threshold=0.01),
    }
    results, cache = [], {}
    for name, build in ideas.items():
        det = build()
        per = [run_detector(det, frames) for _, _, frames in clips]
        cache[name] = [p[0] for p in per]
        results.append((name, cache[name], sum(p[1] for p in per)))
    # flip TTA on the exported YOLOX
    det = ideas["yolox_nano 416 (exported)"]()
    per = [run_detector(det, frames, flip=True) for _, _, frames in clips]
    results.append(("yolox_nano 416 + flip TTA", [p[0] for p in per], sum(p[1] for p in per)))
    # two models fused
    fused = [fuse([a, b], 0.55) for a, b in zip(cache["yolox_nano 576x480"], cache["yolov8n_int8 640"])]
    results.append(("yolox 576x480 + yolov8n fused", fused, None))
    # tracker output as detections
    for base in ("yolox_nano 416 (exported)", "yolox_nano 576x480"):
        tracked = []
        for (video, gt, frames), dets in zip(clips, cache[base]):
            tracker = make_tracker("bytetrack")
            for f, image in frames:
                tracker.update(dets.for_frame(f), f, image)
            t = tracker.result(25.0)
            mean = t.groupby("track_id")["score"].transform("mean").to_numpy()
            tracked.append(Detections(t["frame"], t[["x1", "y1", "x2", "y2"]].to_numpy(), mean,
                                      t["class"].map({"car": 2, "motorcycle": 3, "bus": 4, "truck": 5,
                                                      "person": 0, "bicycle": 1}).to_numpy()))
        results.append((f"{base} -> ByteTrack boxes", tracked, None))
    rows = []
    n_frames = sum(len(c[2]) for c in clips)
    for name, dets_per_clip, seconds in results:
        g_f, g_b, d_f, d_b, d_s, off = [], [], [], [], [], 0
        for (video, gt, frames), dets in zip(clips, dets_per_clip):
            veh = dets[np.isin(dets.class_id, VEHICLE_CLASS_IDS)]
            sel = (gt["frame"] % args.every == 0).to_numpy()
            vsel = veh.frame % args.every == 0
            g_f.append(gt["frame"].to_numpy()[sel] + off)
            g_b.append(gt[["x1", "y1", "x2", "y2"]].to_numpy()[sel])
            d_f.append(veh.frame[vsel] + off)
            d_b.append(veh.xyxy_px[vsel])
            d_s.append(veh.score[vsel])
            off += len(frames)
        r = average_precision(*(np.concatenate(x) for x in (g_f, g_b, d_f, d_b, d_s)))
        small = []
        for (video, gt, frames), dets in zip(clips, dets_per_clip):
            small.append(gt[(gt["y2"] - gt["y1"]) < 30])
        rows.append({"idea": name, "AP50": r["ap"], "recall": r["recall"],
                     "ms/frame": None if seconds is None else 1e3 * seconds / n_frames})
    with pd.option_context("display.width", 200, "display.float_format", "{:.3f}".format):
        print(pd.DataFrame(rows).to_string(index=False))


if __name__ == "__main__":
    main()
