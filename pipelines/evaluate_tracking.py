"""Detector + tracker accuracy on the labelled JamCam clips (real human annotations).

Prints per clip and overall: vehicle detection AP50 (class-agnostic, every annotated box), MOTA, IDF1, HOTA
(trackeval), ID switches and frames per second, for each tracker on the same detections.

    python pipelines/evaluate_tracking.py [--data ../shared/data/jamcam_labelled] [--detector yolox_nano]
        [--trackers bytetrack deepsort] [--frame-stride 3] [--peer-python /path/to/venv/bin/python] [--json results.json]

The peer (roboflow ``trackers`` ByteTrack) runs in its own venv via ``--peer-python``, on our detections.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

from topview.classes import VEHICLE_CLASS_IDS
from topview.detect import make_detector
from topview.evaluation.detection import average_precision
from topview.evaluation.tracking import combine, mot_metrics
from topview.io.manifest import load_manifest, parse_manifest
from topview.io.mot import read_mot
from topview.io.video import ClipReader, batched
from topview.track import make_tracker
from topview.types import Detections

HERE = Path(__file__).resolve().parent
VEHICLES = {"car", "motorcycle", "bus", "truck"}


def detect_clip(path: Path, detector, max_frames: int | None) -> tuple[Detections, int, float, float]:
    """All detections of a clip, its frame count, fps, and detector-only seconds."""
    parts, spent, n = [], 0.0, 0
    with ClipReader(path) as reader:
        fps = reader.info.fps
        for batch in batched(reader.frames(max_frames=max_frames), detector.batch_size):
            t0 = time.perf_counter()
            parts.append(detector.detect([f.image_bgr for f in batch], [f.index for f in batch]))
            spent += time.perf_counter() - t0
            n += len(batch)
    return Detections.concatenate(parts), n, fps, spent


def track_clip(path: Path, dets: Detections, tracker, num_frames: int, fps: float,
               stride: int = 1) -> tuple[pd.DataFrame, float]:
    """The tracker over a clip's detections; with ``stride`` k on every k-th frame only (as the pipeline runs with
    ``detector.frame_stride``), its interpolation filling the frames between."""
    spent = 0.0
    with ClipReader(path) as reader:
        for frame in reader.frames(max_frames=num_frames, stride=stride):
            t0 = time.perf_counter()
            tracker.update(dets.for_frame(frame.index), frame.index, frame.image_bgr)
            spent += time.perf_counter() - t0
    t0 = time.perf_counter()
    table = tracker.result(fps)
    return table, spent + time.perf_counter() - t0


def run_peer(python: str, dets: Detections, num_frames: int, fps: float, extra: list[str]) -> pd.DataFrame:
    with tempfile.TemporaryDirectory() as tmp:
        npz, out = Path(tmp) / "dets.npz", Path(tmp) / "out.txt"
        np.savez(npz, frame=dets.frame, xyxy=dets.xyxy_px, score=dets.score, class_id=dets.class_id,
                 num_frames=num_frames, fps=fps)
        subprocess.run([python, str(HERE / "peer_bytetrack.py"), str(npz), str(out), *extra], check=True)
        return read_mot(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, default=HERE.parent.parent / "shared/data/jamcam_labelled")
    ap.add_argument("--manifest", type=Path, default=HERE.parent / "data_manifest.yaml")
    ap.add_argument("--detector", default=None, help="model name or path (default: the manifest's)")
    ap.add_argument("--det-threshold", type=float, default=0.01,
                    help="score kept from the detector (AP needs the low end; trackers apply their own)")
    ap.add_argument("--trackers", nargs="+", default=["bytetrack", "deepsort"])
    ap.add_argument("--peer-python", default=None, help="python of a venv with roboflow trackers 2.6.1")
    ap.add_argument("--max-frames", type=int, default=None)
    ap.add_argument("--frame-stride", type=int, default=None,
                    help="track on every Nth frame's detections (default: the manifest's detector.frame_stride)")
    ap.add_argument("--json", type=Path, default=None, help="also write the figures here")
    args = ap.parse_args(argv)

    manifest = load_manifest(args.manifest) if args.manifest.exists() else parse_manifest({})
    stride = args.frame_stride or manifest.detector.frame_stride
    detector = make_detector(args.detector or manifest.detector.model, manifest,
                             score_threshold=args.det_threshold)
    videos = sorted((args.data / "videos").glob("*.mp4"))
    if not videos:
        print(f"no labelled clips under {args.data}/videos", file=sys.stderr)
        return 2
    variants = list(args.trackers) + (["peer-default", "peer-0.4"] if args.peer_python else [])
    rows, raws = [], {v: [] for v in variants}
    all_ap = {"gt_frame": [], "gt": [], "det_frame": [], "det": [], "score": []}
    frame_offset = 0
    unannotated: list[str] = []
    for video in videos:
        gt = read_mot(args.data / "mot_gt" / f"{video.stem}.txt")
        dets, n, fps, det_s = detect_clip(video, detector, args.max_frames)
        if gt.empty:
            # e.g. the 08926 clip: vehicles are plainly visible but nobody annotated them, so every detection
            # would count as a false positive. Report it, keep it out of the scores.
            unannotated.append(f"{video.stem}: no annotations; {len(dets)} detections "
                               f"({n / det_s:.1f} fps), left out of AP and MOT scores")
            continue
        gt = gt[gt["frame"] < n]
        veh = dets[np.isin(dets.class_id, VEHICLE_CLASS_IDS)]
        ap50 = average_precision(gt["frame"], gt[["x1", "y1", "x2", "y2"]].to_numpy(), veh.frame, veh.xyxy_px,
                                 veh.score)
        all_ap["gt_frame"].append(gt["frame"].to_numpy() + frame_offset)
        all_ap["gt"].append(gt[["x1", "y1", "x2", "y2"]].to_numpy())
        all_ap["det_frame"].append(veh.frame + frame_offset)
        all_ap["det"].append(veh.xyxy_px)
        all_ap["score"].append(veh.score)
        frame_offset += n
        tracker_dets = dets[dets.score >= manifest.tracker.low_score]
        for variant in variants:
            if variant.startswith("peer"):
                extra = [] if variant == "peer-default" else ["--activation", "0.4", "--high", "0.4"]
                t0 = time.perf_counter()
                # the peer's published figures were on YOLOX-Nano boxes with score >= 0.1
                peer_dets = dets[(dets.score >= 0.1) & np.isin(dets.class_id, VEHICLE_CLASS_IDS)]
                pred = run_peer(args.peer_python, peer_dets, n, fps, extra)
                trk_s = time.perf_counter() - t0
            else:
                tracker = make_tracker(variant, manifest.tracker, models=manifest.models, frame_stride=stride)
                pred, trk_s = track_clip(video, tracker_dets, tracker, n, fps, stride)
                pred = pred[pred["class"].isin(VEHICLES)]
            m = mot_metrics(gt, pred, n)
            raws[variant].append(m["raw"])
            rows.append({"clip": video.stem[-11:], "tracker": variant, "frames": n, "gt_boxes": len(gt),
                         "AP50": ap50["ap"], "recall": ap50["recall"], "MOTA": m["MOTA"], "IDF1": m["IDF1"],
                         "HOTA": m["HOTA"], "IDSW": m["IDSW"], "FP": m["FP"], "FN": m["FN"],
                         "det_fps": n / det_s, "track_fps": n / max(trk_s, 1e-9)})
    overall_ap = average_precision(*(np.concatenate(all_ap[k]) for k in ("gt_frame", "gt", "det_frame", "det",
                                                                          "score")))
    for variant in variants:
        c = combine(raws[variant])
        sub = [r for r in rows if r["tracker"] == variant]
        rows.append({"clip": "OVERALL", "tracker": variant, "frames": sum(r["frames"] for r in sub),
                     "gt_boxes": sum(r["gt_boxes"] for r in sub), "AP50": overall_ap["ap"],
                     "recall": overall_ap["recall"], "MOTA": c["MOTA"], "IDF1": c["IDF1"], "HOTA": c["HOTA"],
                     "IDSW": c["IDSW"], "FP": c["FP"], "FN": c["FN"],
                     "det_fps": np.mean([r["det_fps"] for r in sub]),
                     "track_fps": np.mean([r["track_fps"] for r in sub])})
    table = pd.DataFrame(rows)
    print(f"detector: {detector.name} (score >= {args.det_threshold}), trackers on boxes >= "
          f"{manifest.tracker.low_score}" + (f", on every {stride}th frame" if stride > 1 else "")
          + "; vehicles only (the annotations hold no people)")
    with pd.option_context("display.width", 200, "display.max_columns", 30, "display.float_format", "{:.3f}".format):
        print(table.to_string(index=False))
    for line in unannotated:
        print(line)
    if args.json:
        args.json.write_text(table.to_json(orient="records", indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
