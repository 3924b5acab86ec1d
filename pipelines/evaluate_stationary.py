"""The stationary flag of ``tracks.parquet`` against the annotators' stopped / parked flags on the labelled
JamCam clips (real footage, human labels).

Each annotated clip runs through the whole pipeline as ``topview run`` does (YOLOX, ByteTrack, the automatic
metric camera, speeds from the ground track); our boxes are matched to the annotated ones (IoU >= 0.5) and the
flags compared on the matched pairs. A vehicle is stationary when its smoothed ground speed is under 0.5 m/s;
the annotators' flag is their judgement, so crawling queues disagree either way.

    python pipelines/evaluate_stationary.py [--data ../shared/data/jamcam_labelled] [--manifest data_manifest.yaml]
        [--max-frames N]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

from topview.evaluation.labelled import annotated_runs
from topview.evaluation.stationary import (flag_agreement, leave_one_clip_out, match_boxes, read_cvat_attributes,
                                          threshold_sweep)

#: speed thresholds the sweep tries (m/s); the pipeline's is 0.5
THRESHOLDS_MPS = (0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 2.5, 3.0)

HERE = Path(__file__).resolve().parent


def evaluate(data: Path, manifest: Path, max_frames: int | None = None) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The agreement table per clip and pooled, and the matched pairs of every clip (with ``clip``)."""
    rows, pooled = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for video, attrs, run in annotated_runs(data, manifest, tmp, max_frames):
            truth = read_cvat_attributes(attrs)
            if max_frames:
                truth = truth[truth["frame"] < max_frames]
            ours = pd.read_parquet(run / "tracks.parquet")
            pairs = match_boxes(ours[["frame", "track_id", "x1", "y1", "x2", "y2", "stationary", "speed_mps"]],
                                truth)
            camera = video.stem.split("_")[-1]
            rows.append({"clip": camera, "annotated": len(truth), "ours": len(ours),
                         **flag_agreement(pairs["stopped"], pairs["stationary"])})
            pooled.append(pairs.assign(clip=camera))
            stopped = pairs["stopped"].to_numpy(bool)
            print(f"  {camera}: ground speed (m/s) of matched boxes the annotators call stopped: median "
                  f"{np.nanmedian(pairs['speed_mps'][stopped]):.2f}; moving: median "
                  f"{np.nanmedian(pairs['speed_mps'][~stopped]):.2f}, 10th percentile "
                  f"{np.nanpercentile(pairs['speed_mps'][~stopped], 10):.2f}")
    allp = pd.concat(pooled, ignore_index=True) if pooled else pd.DataFrame()
    if pooled:
        rows.append({"clip": "both", "annotated": sum(r["annotated"] for r in rows),
                     "ours": sum(r["ours"] for r in rows), **flag_agreement(allp["stopped"], allp["stationary"])})
    return pd.DataFrame(rows).set_index("clip"), allp


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, default=HERE.parent.parent / "shared/data/jamcam_labelled")
    ap.add_argument("--manifest", type=Path, default=HERE.parent / "data_manifest.yaml")
    ap.add_argument("--max-frames", type=int)
    args = ap.parse_args()
    print("== Labelled JamCam clips: our stationary flag against the annotators' stopped / parked ==")
    table, pairs = evaluate(args.data, args.manifest, args.max_frames)
    cols = ["annotated", "ours", "pairs", "truth_share", "our_share", "accuracy", "majority_accuracy", "precision",
            "recall", "f1"]
    with pd.option_context("display.width", 200, "display.float_format", "{:.3f}".format):
        print(table[cols].to_string())
        if pairs.empty or pairs["clip"].nunique() < 2:
            return
        sweep = threshold_sweep(pairs, THRESHOLDS_MPS)
        print("\n== The flag at other speed thresholds (F1 of stopped / accuracy; unknown speed: moving) ==")
        print(sweep.to_string())
        print("\n== A threshold picked on the other clips (best mean F1), scored on the clip left out ==")
        print(leave_one_clip_out(sweep).to_string())


if __name__ == "__main__":
    main()
