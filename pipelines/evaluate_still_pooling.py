"""What pooling several stills of one view gains (``topview camera STILL --pool STILL2 ...``), measured two ways.

1. Synthetic scenes, exact truth: frames of each scene's clip taken as stills (their true boxes, 2% jitter, as
   the road users a detector would find in each; no trajectories), calibrated one still at a time, three at a
   time and all nine together (:func:`topview.camera.stills.pool_stills`), against the clip's own calibration.
   The error is the median ground-position error within 40 m of every road user of the clip under that camera.
2. TfL's time series of real JamCam stills (``../shared/data/stills/time_series``, no ground truth): per camera,
   how far apart the stills' cameras are one at a time and pooled with one still left out in turn, in camera
   height and in two ground distances that every camera measures between the same pixels (one along the image's
   centre column, one across its lower part).

    python pipelines/evaluate_still_pooling.py [--seeds 12] [--frames 200] [--only synth|tfl]
"""

from __future__ import annotations

import argparse
import json
import re
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

HERE = Path(__file__).resolve().parent
STILLS = HERE.parent.parent / "shared/data/stills/time_series"
SYNTH_STILLS = 9  # stills per synthetic scene, spread over its clip


def clip_frames(path: Path, indices) -> list[np.ndarray]:
    from topview.io.video import ClipReader

    wanted, out = set(int(i) for i in indices), {}
    with ClipReader(path) as reader:
        for f in reader.frames(strict=False):
            if f.index in wanted:
                out[f.index] = f.image_bgr
    return [out[int(i)] for i in indices]


def synthetic(seeds: int, frames: int) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Check 1: per scene and calibration, the median position error within 40 m and the camera height's and
    focal length's log errors; and their summary by how many stills were pooled."""
    from evaluate_geometry import detector_like_tracks, render_scenes

    from topview.camera.select import calibrate_clip
    from topview.camera.stills import pool_stills
    from topview.camera.view import clip_background
    from topview.geometry.observations import build_observations

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        renders, weathers = render_scenes(Path(tmp), seeds, frames)
        for k, (render, weather) in enumerate(zip(renders, weathers)):
            truth = json.loads(render.truth_json.read_text())
            c = truth["camera"]
            objects = pd.read_parquet(render.objects)
            tracks = detector_like_tracks(objects, c, k)
            near = objects["distance_m"].to_numpy() < 40
            index = list(zip(objects["frame"], objects["object_id"]))
            at = np.linspace(0, frames - 1, SYNTH_STILLS).round().astype(int)
            stills = clip_frames(render.video, at)
            users = [tracks[tracks["frame"] == i].assign(frame=0, t_s=0.0) for i in at]

            def score(how: str, cal, geometry) -> None:
                obs = build_observations(tracks, cal, truth["fps"], float(geometry.vp[0])).set_index(
                    ["frame", "track_id"]).loc[index]
                err = np.hypot(*(obs[["x_m", "y_m"]].to_numpy() - objects[["bev_x_m", "bev_y_m"]].to_numpy()).T)
                rows.append({"seed": 500 + k, "weather": weather, "calibration": how,
                             "median_error_within_40m": float(np.median(err[near])),
                             "height_log_error": abs(np.log(cal.camera.height_m / c["height_m"])),
                             "focal_log_error": abs(np.log(cal.camera.focal_px / c["focal_px"]))})

            score("the clip (background and tracks)", *calibrate_clip(clip_background(render.video), tracks,
                                                                       mode="metric"))
            groups = {"1 still": [[i] for i in range(SYNTH_STILLS)],
                      "3 stills pooled": [list(range(j, SYNTH_STILLS, 3)) for j in range(3)],
                      f"{SYNTH_STILLS} stills pooled": [list(range(SYNTH_STILLS))]}
            for how, members in groups.items():
                for m in members:
                    background, pooled = pool_stills([stills[i] for i in m], [users[i] for i in m])
                    score(how, *calibrate_clip(background, pooled, mode="metric"))
            scene = pd.DataFrame([r for r in rows if r["seed"] == 500 + k])
            errors = scene.groupby("calibration", sort=False)["median_error_within_40m"].median()
            print(f"  seed {500 + k} ({weather}): " + ", ".join(f"{how} {e:.2f} m" for how, e in errors.items()))
    df = pd.DataFrame(rows)
    per_scene = df.groupby(["calibration", "seed"]).median(numeric_only=True)  # a scene's singles count once
    summary = per_scene.groupby("calibration").agg(
        scenes=("median_error_within_40m", "count"),
        median_error_within_40m=("median_error_within_40m", "median"),
        mean_error_within_40m=("median_error_within_40m", "mean"),
        worst_scene_m=("median_error_within_40m", "max"),
        height_log_error=("height_log_error", "median"), focal_log_error=("focal_log_error", "median"))
    return df, summary


def tfl_groups(folder: Path) -> dict[str, list[Path]]:
    """The time series' stills by camera (TfL's ``00001.08750`` or the roads authority's ``CM_A69A1``), in time
    order; the ``_filtered`` copies left out."""
    groups: dict[str, list[Path]] = {}
    for path in sorted(folder.glob("*")):
        found = re.search(r"(\d{5}\.\d{5}|[A-Z]{2}_[A-Z0-9]+)", path.stem)
        if found and "filtered" not in path.stem:
            groups.setdefault(found.group(1), []).append(path)
    return groups


def tfl(folder: Path) -> pd.DataFrame:
    """Check 2: a row per camera and calibration (each still alone, each leave-one-out pool, all pooled)."""
    from topview.camera.select import calibrate_clip
    from topview.camera.stills import line_up, pool_stills
    from topview.cli.inputs import load_manifest_or_default
    from topview.detect import make_detector
    from topview.detect.still import road_users_in_stills
    from topview.io.images import read_image
    from topview.io.models import ModelNotFoundError

    manifest = load_manifest_or_default(HERE.parent / "data_manifest.yaml")
    try:  # the real stills' road users are half of what is pooled: without a detector, nothing to measure
        make_detector(manifest.detector.model, manifest)
    except ModelNotFoundError as err:
        print(f"  skipped: {err}")
        return pd.DataFrame()
    rows = []
    for camera, paths in tfl_groups(folder).items():
        images = [read_image(p, allow_greyscale=True) for p in paths]
        same, _, _ = line_up(images)
        if len(same) < 3:
            print(f"  {camera}: {len(same)} of {len(paths)} stills show the first one's view: skipped")
            continue
        images = [images[i] for i in same]
        users = road_users_in_stills(images, manifest)
        h, w = images[0].shape[:2]
        along = np.array([[w / 2, 0.95 * h], [w / 2, 0.75 * h]])
        across = np.array([[0.25 * w, 0.9 * h], [0.75 * w, 0.9 * h]])
        n = len(images)
        groups = [("one still", [i]) for i in range(n)] + [("left one out", [j for j in range(n) if j != i])
                                                             for i in range(n)] + [("all pooled", list(range(n)))]
        for how, members in groups:
            background, pooled = pool_stills([images[i] for i in members], [users[i] for i in members])
            if pooled is None:
                pooled = pd.DataFrame(columns=["frame", "track_id", "class", "x1", "y1", "x2", "y2"])
            cal, _ = calibrate_clip(background, pooled, mode="metric")
            g_along, g_across = cal.to_ground(along), cal.to_ground(across)
            rows.append({"camera": camera, "stills": n, "calibration": how,
                         "height_m": cal.camera.height_m, "focal_px": cal.camera.focal_px,
                         "along_m": float(np.hypot(*(g_along[1] - g_along[0]))),
                         "across_m": float(np.hypot(*(g_across[1] - g_across[0]))),
                         "boxes": len(pooled), "road_users": pooled["track_id"].nunique() if len(pooled) else 0})
    return pd.DataFrame(rows)


def tfl_spread(df: pd.DataFrame) -> pd.DataFrame:
    """Per camera, the max / min ratio of each figure over the single stills and over the leave-one-out pools."""
    def ratio(v):
        v = v[np.isfinite(v) & (v > 0)]
        return float(v.max() / v.min()) if len(v) > 1 else np.nan

    spread = (df[df["calibration"] != "all pooled"].groupby(["camera", "calibration"])
              [["height_m", "focal_px", "along_m", "across_m"]].agg(ratio).unstack("calibration"))
    spread.columns = [f"{figure} {how} (max/min)" for figure, how in spread.columns]
    pooled = df[df["calibration"] == "all pooled"].set_index("camera")[["stills", "height_m", "along_m", "across_m"]]
    return pooled.add_prefix("pooled ").join(spread)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=12)
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--only", choices=["synth", "tfl"])
    ap.add_argument("--stills", type=Path, default=STILLS)
    args = ap.parse_args()
    pd.set_option("display.width", 220)
    pd.set_option("display.max_columns", 30)
    if args.only in (None, "synth"):
        print(f"== {args.seeds} synthetic scenes: {SYNTH_STILLS} frames of each clip as stills, one at a time and "
              "pooled, against the clip ==")
        _, summary = synthetic(args.seeds, args.frames)
        print(summary.round(3).to_string())
    if args.only in (None, "tfl"):
        if not args.stills.is_dir():
            print(f"== TfL time series: {args.stills} not found, skipped ==")
            return
        print("== TfL time series (real JamCam stills of one view, minutes apart; no ground truth): the cameras' "
              "spread ==")
        df = tfl(args.stills)
        if len(df):
            print(df.round(2).to_string(index=False))
            print(tfl_spread(df).round(2).to_string())


if __name__ == "__main__":
    main()
