"""Do the people and the vehicles of a clip agree on its camera height, and is the detector to blame where not?

Two checks on real JamCam footage (docs/geometry.md, "People's against vehicles' camera heights"):

1. The labelled clips (human vehicle boxes): each clip runs through the pipeline as ``topview run`` does. YOLOX's
   vehicle boxes are matched to the annotated ones (IoU >= 0.5, boxes clear of the frame's edge) and their sizes
   compared. Both sets of boxes are then fitted under the clip's own camera for the camera height they give.
2. ``--runs DIR`` (a ``topview nightly --out`` folder's ``runs/``): per clip, the people's and the vehicles'
   camera heights, refitted at several multiples of the clip's focal length. A ratio that stays put while the
   focal length moves is a disagreement of sizes, not of the camera.

    python pipelines/evaluate_size_agreement.py [--data ../shared/data/jamcam_labelled] [--runs OUT/runs]
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

from topview.camera.calibrate import MAX_HEIGHT_M, MIN_HEIGHT_M, heights_from_boxes, unit_camera
from topview.camera.pinhole import PinholeCamera
from topview.classes import ANNOTATION_TYPE_TO_CLASS
from topview.evaluation.stationary import match_boxes
from topview.frame_edge import EDGE_PX, whole_boxes

HERE = Path(__file__).resolve().parent
VEHICLES, PEOPLE = ("car", "bus", "truck"), ("person",)
FOCAL_FACTORS = (0.6, 0.8, 1.0, 1.25, 1.6)


def frame_size(calibration: dict) -> tuple[int, int]:
    """The clip's frame (width, height) from its ``calibration.json`` (the principal point is the centre)."""
    width, height = (round(2 * c) for c in calibration["principal_point"])
    return width, height


def unit_camera_of(calibration: dict) -> PinholeCamera | None:
    """The clip's camera at unit height from its ``calibration.json``; None through a lens (its boxes are on the
    frame, the camera on the undistorted canvas) and for a survey or the paper's mode."""
    if calibration.get("mode") != "metric" or calibration.get("lens"):
        return None
    width, height = frame_size(calibration)
    return PinholeCamera(width, height, calibration["focal_px"], 1.0, calibration["tilt_deg"], 0.0,
                         calibration["roll_deg"])


def class_height(cam1: PinholeCamera, tracks: pd.DataFrame, road_yaw_deg: float, classes) -> tuple[float, int]:
    """The median of the per-road-user camera heights within the plausible window, as
    :func:`~topview.camera.calibrate.calibrate_metric` takes them, and how many road users gave one."""
    votes = heights_from_boxes(cam1, tracks, road_yaw_deg, classes=classes)
    votes = votes[(votes >= MIN_HEIGHT_M) & (votes <= MAX_HEIGHT_M)]
    return (float(np.median(votes)) if len(votes) else float("nan")), len(votes)


def labelled_clips(data: Path, manifest: Path) -> pd.DataFrame:
    """Check 1, a row per clip."""
    from topview.cli import main as cli

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for video in sorted((data / "videos").glob("*.mp4")):
            gt_path = data / "mot_gt" / f"{video.stem}_attrs.csv"
            if not gt_path.exists() or pd.read_csv(gt_path).empty:
                print(f"  {video.name}: no annotations, skipped")
                continue
            if cli(["run", str(video), "--manifest", str(manifest), "--out", tmp, "--no-rerun", "-q"]) != 0:
                print(f"  {video.name}: the pipeline failed, skipped")
                continue
            run = next(Path(tmp).glob(f"*/{video.stem}"))
            calibration = json.loads((run / "calibration.json").read_text())
            ours = pd.read_parquet(run / "tracks.parquet")
            ours = ours[~ours["interpolated"]]
            a = pd.read_csv(gt_path)
            truth = pd.DataFrame({"frame": a["frame"] - 1, "track_id": a["id"],
                                  "class": a["type"].map(ANNOTATION_TYPE_TO_CLASS), "x1": a["x"], "y1": a["y"],
                                  "x2": a["x"] + a["w"], "y2": a["y"] + a["h"]})
            width, height = frame_size(calibration)
            vehicles = whole_boxes(ours[ours["class"].isin(VEHICLES)], width, height, EDGE_PX)
            pairs = match_boxes(vehicles[["frame", "x1", "y1", "x2", "y2"]],
                                whole_boxes(truth, width, height, EDGE_PX))
            row = {"clip": video.stem.split("_")[-1], "matched boxes": len(pairs),
                   "width ours/annotated": float(np.median((pairs["x2_ours"] - pairs["x1_ours"])
                                                           / (pairs["x2"] - pairs["x1"]))),
                   "height ours/annotated": float(np.median((pairs["y2_ours"] - pairs["y1_ours"])
                                                            / (pairs["y2"] - pairs["y1"])))}
            cam1 = unit_camera_of(calibration)
            if cam1 is not None:
                for name, boxes in (("ours", ours), ("annotated", truth)):
                    row[f"camera height from {name} (m)"], _ = class_height(cam1, boxes,
                                                                            calibration["road_yaw_deg"], VEHICLES)
            rows.append(row)
    return pd.DataFrame(rows).set_index("clip") if rows else pd.DataFrame()


def nightly_runs(runs: Path) -> pd.DataFrame:
    """Check 2, a row per clip with people and vehicles: their heights and ratio at each focal-length factor."""
    rows = []
    for calibration_path in sorted(runs.glob("*/*/calibration.json")):
        calibration = json.loads(calibration_path.read_text())
        cam1 = unit_camera_of(calibration)
        if cam1 is None:
            continue
        tracks = pd.read_parquet(calibration_path.with_name("tracks.parquet"))
        tracks = tracks[~tracks["interpolated"]]
        row = {"clip": calibration_path.parent.name, "focal_px": calibration["focal_px"]}
        for k in FOCAL_FACTORS:  # the VP and the horizon kept: the tilt and the roll follow the focal length
            cam, ev = unit_camera(calibration["vp"], calibration["horizon"], cam1.width, cam1.height,
                                  focal_px=k * cam1.focal_px)
            people, n_people = class_height(cam, tracks, ev["road_yaw_deg"], PEOPLE)
            vehicles, n_vehicles = class_height(cam, tracks, ev["road_yaw_deg"], VEHICLES)
            if k == 1.0:
                row.update({"people": n_people, "vehicles": n_vehicles, "h people (m)": people,
                            "h vehicles (m)": vehicles})
            row[f"vehicles/people at {k:g}f"] = vehicles / people
        rows.append(row)
    table = pd.DataFrame(rows)
    return table.set_index("clip") if len(table) else table


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, default=HERE.parent.parent / "shared/data/jamcam_labelled")
    ap.add_argument("--manifest", type=Path, default=HERE.parent / "data_manifest.yaml")
    ap.add_argument("--runs", type=Path, help="a `topview nightly --out` folder's runs/, for check 2")
    args = ap.parse_args()
    with pd.option_context("display.width", 250, "display.float_format", "{:.3f}".format):
        print("== Labelled JamCam clips: YOLOX's vehicle boxes against the annotators', and the heights they give ==")
        print(labelled_clips(args.data, args.manifest).to_string())
        if args.runs:
            table = nightly_runs(args.runs)
            both = table[(table["people"] > 0) & (table["vehicles"] > 0)] if len(table) else table
            print(f"\n== {args.runs}: the vehicles' camera height over the people's, at multiples of each clip's "
                  "focal length ==")
            print(table.to_string())
            if len(both):
                ratio = both["vehicles/people at 1f"]
                ratios = both.filter(like="vehicles/people")
                swing = ratios.max(axis=1) - ratios.min(axis=1)
                print(f"\n{len(both)} clips size both: vehicles/people median {ratio.median():.2f} "
                      f"({ratio.min():.2f}-{ratio.max():.2f}), above 1 on {int((ratio > 1).sum())}; over "
                      f"{FOCAL_FACTORS[0]:g}-{FOCAL_FACTORS[-1]:g}x the focal length it moves by "
                      f"{swing.min():.2f}-{swing.max():.2f}")


if __name__ == "__main__":
    main()
