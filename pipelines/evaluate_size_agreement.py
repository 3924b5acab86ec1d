"""Do the people and the vehicles of a clip agree on its camera height, and is the detector to blame where not?

Three checks, two on real JamCam footage and one on BrnoCompSpeed's truth (docs/geometry.md, "People's against
vehicles' camera heights"):

1. The labelled clips (human vehicle boxes): each clip runs through the pipeline as ``topview run`` does. YOLOX's
   vehicle boxes are matched to the annotated ones (IoU >= 0.5, boxes clear of the frame's edge) and their sizes
   compared. Both sets of boxes are then fitted under the clip's own camera for the camera height they give.
2. ``--runs DIR`` (a ``topview nightly --out`` folder's ``runs/``): per clip, the people's and the vehicles'
   camera heights, refitted at several multiples of the clip's focal length. A ratio that stays put while the
   focal length moves is a disagreement of sizes, not of the camera.
3. BrnoCompSpeed (``--brno DIR``; the one real truth of a camera here): every road user the stills' detector finds
   in a session's ``screen.png`` is fitted under the camera of the calibration fitted to that session's ground truth
   (``results_camera_calibrations.json``'s ``dubska_optimal_calib``: its two VPs, at the height that reproduces the
   surveyed distances), so each class's reading of the camera height over the true one is the bias of its assumed
   size and shape, with no error of ours in the camera. It runs twice: on the 1080p stills and on the stills
   resampled to JamCam's 352 px, where a person is 10-20 px tall, as loose small boxes would bias a London scale.

    python pipelines/evaluate_size_agreement.py [--data ../shared/data/jamcam_labelled] [--runs OUT/runs]
        [--brno ../shared/data/brnocompspeed] [--still-input-size 960]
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
from topview.evaluation.labelled import annotated_runs
from topview.evaluation.stationary import match_boxes
from topview.frame_edge import EDGE_PX, whole_boxes

HERE = Path(__file__).resolve().parent
VEHICLES, PEOPLE = ("car", "bus", "truck"), ("person",)
FOCAL_FACTORS = (0.6, 0.8, 1.0, 1.25, 1.6)
#: JamCam's frame width: check 3 also runs on the stills resampled to it, where a person is 10-20 px tall
JAMCAM_WIDTH = 352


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
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for video, gt_path, run in annotated_runs(data, manifest, tmp):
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


def truth_fitted_camera(calibration: dict, pairs: list[dict], width: int, height: int):
    """The camera of a published BrnoCompSpeed calibration (its road VP and second VP; the principal point at the
    centre, as ours) at unit height, the height that reproduces the surveyed distances (the median of true over
    unit-camera distances), and the pairs' median relative error once scaled, a check of the camera's shape."""
    from topview.camera.calibrate import focal_from_vps

    vp1, vp2 = (np.asarray(calibration[k][:2], float) for k in ("vp1", "vp2"))
    d = vp2 - vp1
    horizon = np.array([-d[1], d[0], d[1] * vp1[0] - d[0] * vp1[1]]) / np.hypot(*d)
    horizon = horizon if horizon[1] > 0 else -horizon  # a x + b y + c = 0 with b > 0, as the VP estimators give it
    cam1, ev = unit_camera(vp1, horizon, width, height, focal_px=focal_from_vps(vp1, vp2, width, height))
    p1, p2 = (np.array([np.asarray(p[k], float)[:2] / p[k][2] for p in pairs]) for k in ("p1", "p2"))
    unit = np.linalg.norm(cam1.ground_from_image(p1) - cam1.ground_from_image(p2), axis=1)
    true = np.array([p["distance"] for p in pairs])
    height_m = float(np.median(true / unit))
    return cam1, ev["road_yaw_deg"], height_m, float(np.median(np.abs(unit * height_m / true - 1)))


def brno_sessions(root: Path, manifest: Path, still_input_size: int | None = None,
                  width: int | None = None) -> list[dict]:
    """Each of the 12 sessions' truth-fitted camera (:func:`truth_fitted_camera`) and the road users the stills'
    detector finds in its ``screen.png``, found once for every size tried on them. ``width``: the still, its
    pairs and the published VPs resampled to that many pixels across first (JamCam's 352: are small boxes
    looser?)."""
    import cv2

    from topview.detect.still import road_users_in_still
    from topview.io.manifest import load_manifest

    m = load_manifest(manifest)
    if still_input_size:
        m = m.model_copy(update={"detector": m.detector.model_copy(update={"input_size": still_input_size})})
    published = json.loads((root / "results_camera_calibrations.json").read_text())
    sessions = []
    for session_dir in sorted((root / "dataset").glob("session[0-3]_*")):
        image = cv2.imread(str(session_dir / "screen.png"))
        pairs = json.loads((session_dir / "gt_data.json").read_text())["distanceMeasurement"]
        calibration = published[session_dir.name]["dubska_optimal_calib"]
        if width:
            k = width / image.shape[1]
            image = cv2.resize(image, (width, round(image.shape[0] * k)), interpolation=cv2.INTER_AREA)
            pairs = [{**p, **{e: [p[e][0] * k, p[e][1] * k, p[e][2]] for e in ("p1", "p2")}} for p in pairs]
            calibration = {**calibration, **{v: [calibration[v][0] * k, calibration[v][1] * k] for v in ("vp1", "vp2")}}
        cam1, yaw, true_m, shape_err = truth_fitted_camera(calibration, pairs, image.shape[1], image.shape[0])
        found = road_users_in_still(image, m)
        sessions.append({"session": session_dir.name, "cam1": cam1, "road_yaw_deg": yaw, "true_m": true_m,
                         "shape_err": shape_err, "found": found if found is not None else pd.DataFrame()})
    return sessions


def brno_truth(sessions: list[dict], sizes: dict | None = None) -> pd.DataFrame:
    """Check 3, a row per road user of :func:`brno_sessions`: the camera height it reads under its session's
    truth-fitted camera, over that camera's. ``sizes``: class sizes over the defaults (``geometry.class_sizes_m``)."""
    rows = []
    for s in sessions:
        for cls, classes in (("person", PEOPLE), ("vehicle", VEHICLES)):
            users = s["found"][s["found"]["class"].isin(classes)] if len(s["found"]) else s["found"]
            if not len(users):
                continue
            # heights_from_boxes keeps one vote per track; each box of a still is its own road user
            votes = heights_from_boxes(s["cam1"], users.assign(track_id=np.arange(len(users))), s["road_yaw_deg"],
                                       classes=classes, sizes=sizes)
            rows += [{"session": s["session"], "class": cls, "read_m": v, "true_m": s["true_m"],
                      "ratio": v / s["true_m"], "shape_err": s["shape_err"]} for v in votes]
    return pd.DataFrame(rows)


def print_brno_truth(sessions: list[dict], width: int | None) -> None:
    """Check 3's tables: each class's reading over the truth, per class and per session, and with KITTI's car."""
    from evaluate_geometry import KITTI_CAR_M  # a European fleet's mean car, beside the 4.5 x 1.8 x 1.5 m

    users = brno_truth(sessions)
    at = f", the stills resampled to {width} px wide" if width else ""
    print(f"\n== BrnoCompSpeed{at}: the camera height each road user reads under the truth-fitted camera, over "
          "that camera's ==")
    shape_err = users.groupby("session")["shape_err"].first()
    print(f"(the truth-fitted cameras reproduce the surveyed pairs to {shape_err.median():.1%} in the median "
          f"session, {shape_err.max():.1%} at worst)")
    summary = users.groupby("class")["ratio"].describe(percentiles=[0.25, 0.5, 0.75])
    print(summary[["count", "25%", "50%", "75%"]].to_string())
    print(users.groupby(["session", "class"])["ratio"].agg(["count", "median"]).unstack().to_string())
    kitti = brno_truth(sessions, sizes={"car": KITTI_CAR_M})
    ratio = kitti.loc[kitti["class"] == "vehicle", "ratio"].quantile([0.25, 0.5, 0.75]).to_numpy()
    print(f"the vehicles with KITTI's mean car ({' x '.join(f'{d:g}' for d in KITTI_CAR_M)} m): median "
          f"{ratio[1]:.3f} (quartiles {ratio[0]:.3f}-{ratio[2]:.3f})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, default=HERE.parent.parent / "shared/data/jamcam_labelled")
    ap.add_argument("--manifest", type=Path, default=HERE.parent / "data_manifest.yaml")
    ap.add_argument("--runs", type=Path, help="a `topview nightly --out` folder's runs/, for check 2")
    ap.add_argument("--brno", type=Path, default=HERE.parent.parent / "shared/data/brnocompspeed",
                    help="BrnoCompSpeed's folder, for check 3")
    ap.add_argument("--still-input-size", type=int, help="check 3's detector input (default the manifest's)")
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
        if not (args.brno / "dataset").is_dir():
            print(f"\n{args.brno}: no BrnoCompSpeed sessions there, check 3 skipped")
        else:
            for width in (None, JAMCAM_WIDTH):
                print_brno_truth(brno_sessions(args.brno, args.manifest, args.still_input_size, width), width)

if __name__ == "__main__":
    main()
