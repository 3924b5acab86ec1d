"""What ground-plane trajectory cleaning does to MOTA / IDF1 / HOTA on the labelled JamCam clips.

Per clip: YOLOX-Nano -> ByteTrack (the defaults) -> the geometry stage (automatic metric camera, BEV metres) ->
:func:`topview.analytics.clean_trajectories` with each step on its own and all together. Boxes are untouched;
cleaning only re-labels (stitch/split) and drops (spikes, short tracks) rows, so the change in the scores is the
cleaning's alone. Rows without a ground position (above the horizon) pass through unchanged.

    python pipelines/evaluate_cleaning.py [--data ../shared/data/jamcam_labelled] [--max-frames N]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np
import pandas as pd

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from evaluate_tracking import VEHICLES, detect_clip, track_clip  # noqa: E402

from topview.analytics.clean import CleaningConfig, clean_trajectories  # noqa: E402
from topview.detect import make_detector  # noqa: E402
from topview.evaluation.tracking import combine, mot_metrics  # noqa: E402
from topview.io.manifest import load_manifest  # noqa: E402
from topview.io.mot import read_mot  # noqa: E402
from topview.pipeline import geometry_stage  # noqa: E402
from topview.track import make_tracker  # noqa: E402

OFF = dict(stitch_max_gap_s=0.0, min_duration_s=0.0, min_observations=0, jump_slack_m=1e9, reversal_min_mps=1e9,
           fill_max_gap_s=0.0)
VARIANTS = {
    "tracker only": None,
    "drop spikes/jumps + split": CleaningConfig(**{**OFF, "jump_slack_m": 3.0, "reversal_min_mps": 2.5}),
    "stitch fragments": CleaningConfig(**{**OFF, "stitch_max_gap_s": 4.0}),
    "drop short tracks": CleaningConfig(**{**OFF, "min_duration_s": 0.5, "min_observations": 3}),
    "fill gaps": CleaningConfig(**{**OFF, "fill_max_gap_s": 2.0}),
    "all (default)": CleaningConfig(),
}


def cleaned(obs: pd.DataFrame, config: CleaningConfig | None) -> pd.DataFrame:
    if config is None:
        return obs
    ok = np.isfinite(obs[["x_m", "y_m"]].to_numpy()).all(1)
    pos = obs[ok].assign(x=obs["x_m"], y=obs["y_m"], range_m=np.hypot(obs["x_m"], obs["y_m"]))
    out, _ = clean_trajectories(pos, config)
    rest = obs[~ok].assign(track_id=obs["track_id"] + 10**6)
    return pd.concat([out, rest], ignore_index=True)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, default=HERE.parent.parent / "shared/data/jamcam_labelled")
    ap.add_argument("--manifest", type=Path, default=HERE.parent / "data_manifest.yaml")
    ap.add_argument("--max-frames", type=int, default=None)
    args = ap.parse_args(argv)
    manifest = load_manifest(args.manifest)
    detector = make_detector(manifest.detector.model, manifest, score_threshold=manifest.tracker.low_score)
    rows, raws = [], {v: [] for v in VARIANTS}
    for video in sorted((args.data / "videos").glob("*.mp4")):
        gt = read_mot(args.data / "mot_gt" / f"{video.stem}.txt")
        if gt.empty:
            print(f"{video.stem}: no annotations, left out")
            continue
        dets, n, fps, _ = detect_clip(video, detector, args.max_frames)
        gt = gt[gt["frame"] < n]
        tracks, _ = track_clip(video, dets, make_tracker("bytetrack", manifest.tracker), n, fps)
        obs, _, warnings = geometry_stage(video, tracks, fps, None)
        for name, config in VARIANTS.items():
            pred = cleaned(obs, config)
            pred = pred[pred["class"].isin(VEHICLES)]
            m = mot_metrics(gt, pred, n)
            raws[name].append(m["raw"])
            rows.append({"clip": video.stem[-11:], "variant": name, "tracks": pred["track_id"].nunique(),
                         **{k: m[k] for k in ("MOTA", "IDF1", "HOTA", "IDSW", "FP", "FN")}})
    for name in VARIANTS:
        c = combine(raws[name])
        rows.append({"clip": "OVERALL", "variant": name,
                     "tracks": sum(r["tracks"] for r in rows if r["variant"] == name),
                     **{k: c[k] for k in ("MOTA", "IDF1", "HOTA", "IDSW", "FP", "FN")}})
    with pd.option_context("display.width", 200, "display.float_format", "{:.3f}".format):
        print(pd.DataFrame(rows).to_string(index=False))
    print("cleaning defaults:", dataclasses.asdict(CleaningConfig()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
