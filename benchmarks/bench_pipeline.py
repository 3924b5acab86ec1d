"""Time per frame of the clip pipeline, split into decode / detect / track / write, beside the detector alone.

    python benchmarks/bench_pipeline.py [--clips ...] [--detector yolox_nano] [--tracker bytetrack] [--repeat 2]

Prints one row per clip and the ratio pipeline fps / detector-alone fps (target >= 0.8 on 2 cores), for the
decode + detect + track + write stages alone and with the geometry stage (VP, camera, 3D boxes, BEV) added, with
and without the features followed for the motion VP (their time counts as tracking).
Detector-alone and pipeline runs alternate in one run, so machine noise hits them alike.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import pandas as pd

from topview.detect import make_detector
from topview.io.manifest import load_manifest
from topview.io.video import ClipReader, batched
from topview.pipeline import run_clip

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_CLIPS = sorted((ROOT.parent / "shared/data/jamcam_labelled/videos").glob("*.mp4"))[:2]


def detector_alone(clip: Path, detector) -> tuple[float, int]:
    """Seconds of detector inference only, on frames decoded beforehand."""
    with ClipReader(clip) as reader:
        frames = [f for f in reader.frames()]
    t0 = time.perf_counter()
    for batch in batched(iter(frames), detector.batch_size):
        detector.detect([f.image_bgr for f in batch], [f.index for f in batch])
    return time.perf_counter() - t0, len(frames)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--clips", nargs="+", type=Path, default=DEFAULT_CLIPS)
    ap.add_argument("--detector", default=None)
    ap.add_argument("--tracker", default=None)
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args()
    manifest = load_manifest(ROOT / "data_manifest.yaml")
    detector = make_detector(args.detector or manifest.detector.model, manifest)
    # the geometry stage without the features followed for the motion VP (geometry.motion_vp: false)
    no_motion = manifest.model_copy(update={"geometry": manifest.geometry.model_copy(update={"motion_vp": False})})
    rows = []
    with tempfile.TemporaryDirectory() as out:
        for clip in args.clips:
            detector_alone(clip, detector)  # warm-up
            for _ in range(args.repeat):
                for stages, geometry, m in (("issue-2 stages", False, manifest), ("+geometry", True, manifest),
                                            ("+geometry, no motion VP", True, no_motion)):
                    det_s, n = detector_alone(clip, detector)
                    t0 = time.perf_counter()
                    result = run_clip(clip, m, out_root=out, detector=detector, tracker=args.tracker,
                                      geometry=geometry)
                    total = time.perf_counter() - t0
                    t = result.times
                    rows.append({"clip": clip.stem[-11:], "stages": stages,
                                 "frames": n, "detector_alone_fps": n / det_s, "pipeline_fps": n / total,
                                 "ratio": det_s / total, "decode_ms": 1e3 * t.decode_s / n,
                                 "detect_ms": 1e3 * t.detect_s / n, "track_ms": 1e3 * t.track_s / n,
                                 "geometry_ms": 1e3 * t.geometry_s / n, "write_ms": 1e3 * t.write_s / n,
                                 "other_ms": 1e3 * (total - t.decode_s - t.detect_s - t.track_s - t.geometry_s
                                                    - t.write_s) / n})
    table = pd.DataFrame(rows)
    summary = table.drop(columns="clip").groupby("stages").median().reset_index()
    summary.insert(0, "clip", "MEDIAN")
    with pd.option_context("display.width", 200, "display.float_format", "{:.2f}".format):
        print(f"detector {detector.name}, tracker {args.tracker or manifest.tracker.name}, per-frame ms by stage")
        print(pd.concat([table, summary]).to_string(index=False))


if __name__ == "__main__":
    main()
