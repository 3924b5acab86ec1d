"""Vanishing point / horizon accuracy, one table per benchmark, every method (the losers too).

    python pipelines/evaluate_vp.py [--methods lines cnn auto tracks] [--only york brno jamcam synth]

- York Urban (102 images): horizon error (largest vertical gap between estimated and true horizon inside the
  image, over image height) summarised as AUC of its cumulative curve up to 0.25, against ``gt_data.yml``'s
  horizon and against the line through the two horizontal VPs of YUD's own labels (the two truths disagree; the
  table scores each against the other too); and the angle (deg, with the true K) between our road VP's direction
  and the nearest of the three true orthogonal VP directions. Also the line estimator's two horizon heights
  alone (horizontal VPs, zenith's polar line) and a two-fold cross-validation of the zenith's share.
- BrnoCompSpeed sessions 0-3 (12 views, screen.png only): road VP error against the lane-line VP, as the angle at
  the image's bottom centre, as the 3D angle with the published (Dubska BMVC14) focal length, and in pixels.
- Labelled JamCam clips: against the VP fitted from the annotated tracks (our track estimator on the human boxes);
  also the VP's offset from it in x (the road's direction: on a curving road, where along the curve) and in y (the
  horizon's height, which sets the tilt and so the metric scale).
- Synthetic test scenes (seeds never used in training): bottom-centre angle, and the paper's normalised MSE.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import cv2
import numpy as np
import pandas as pd

from topview.vp import estimate
from topview.vp.auto import ray_angle_deg

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT.parent / "shared" / "data"


def horizon_error(est, gt, width: int, height: int) -> float:
    """Max vertical distance between two horizons over x in [0, width], divided by height."""
    xs = np.array([0.0, float(width)])
    def y(line):
        a, b, c = line
        return -(a * xs + c) / b
    return float(np.max(np.abs(y(est) - y(gt))) / height)


def auc(errors, limit: float = 0.25) -> float:
    e = np.sort(np.asarray(errors))
    grid = np.linspace(0, limit, 1001)
    cdf = np.searchsorted(e, grid, side="right") / len(e)
    return float(np.trapezoid(cdf, grid) / limit)


def angle3d(vp, vps_true, K) -> float:
    Ki = np.linalg.inv(K)
    d = Ki @ np.append(vp, 1.0)
    d /= np.linalg.norm(d)
    best = 90.0
    for t in vps_true:
        e = Ki @ np.append(t, 1.0)
        e /= np.linalg.norm(e)
        best = min(best, float(np.degrees(np.arccos(np.clip(abs(d @ e), -1, 1)))))
    return best


def york(methods, cnn) -> tuple[pd.DataFrame, pd.DataFrame]:
    root = DATA / "vp_york_urban"
    fs = cv2.FileStorage(str(root / "gt_data.yml"), cv2.FILE_STORAGE_READ)
    horizons = fs.getNode("horizon_lines").mat()
    zeniths = fs.getNode("zeniths").mat()
    meta = json.loads((root / "yud_full_gt_joined.json").read_text())
    rows = []
    for i, m in enumerate(meta):
        img = cv2.imread(str(root / Path(m["image"]).name))
        h, w = img.shape[:2]
        K = np.array(m["K"])
        vps = np.array(m["vps_image_px_first3_orthogonal_then_yudplus_extra"][:3])
        through_vps = yud_vp_horizon(m)
        for method in methods:
            if method in ("tracks", "motion"):  # stills
                continue
            # handheld photographs at eye level, often tilted up: no looking-down prior
            g = estimate(img, method, cnn=cnn, looks_down=False)
            rows.append({"method": method, "image": i, "horizon_err": horizon_error(g.horizon, horizons[i], w, h),
                         "horizon_err_yud_vps": horizon_error(g.horizon, through_vps, w, h),
                         "vp_angle_deg": angle3d(g.vp, vps, K), "confidence": g.confidence})
            if method == "lines":  # the photograph's two horizons apart, and every share between them
                rows += [{"method": f"lines, zenith share {share:.2f}", "image": i,
                          "horizon_err": horizon_error(line, horizons[i], w, h),
                          "horizon_err_yud_vps": horizon_error(line, through_vps, w, h)}
                         for share in ZENITH_SHARES
                         for line in [horizon_with_zenith_share(g.extra["horizon_offsets_px"], share, w, h)]]
        # the two ground truths against each other, and the middle-row baseline against both
        # how the yml horizon was made: the polar line of the yml zenith under a focal length of 640 px (the image
        # width) and YUD's principal point, not under YUD's calibrated 674.9 px
        pp = K[:2, 2]
        yml_polar = {f"(polar of yml zenith, f={f:g} px)": zenith_polar(zeniths[i], f, pp) for f in (640.0, K[0, 0])}
        rows += [{"method": name, "image": i, "horizon_err": horizon_error(line, horizons[i], w, h),
                  "horizon_err_yud_vps": horizon_error(line, through_vps, w, h)}
                 for name, line in (("(gt_data.yml horizon)", horizons[i]), ("(middle row)", [0, 1, -h / 2]),
                                    *yml_polar.items())]
    df = pd.DataFrame(rows)
    shares = df["method"].str.startswith("lines, zenith share ")
    kept = df[~shares | df["method"].isin([f"lines, zenith share {x:.2f}" for x in (0.0, 1.0)])].replace(
        {"method": {"lines, zenith share 0.00": "lines, horizontal VPs alone",
                    "lines, zenith share 1.00": "lines, zenith's polar line alone (f = width)"}})
    table = kept.groupby("method", sort=False).agg(
        horizon_auc=("horizon_err", auc), median_horizon_err=("horizon_err", "median"),
        max_horizon_err=("horizon_err", "max"),
        horizon_auc_yud_vps=("horizon_err_yud_vps", auc), median_vp_angle_deg=("vp_angle_deg", "median"),
        images=("image", "count"))
    return table, zenith_share_cv(df[shares])


#: the zenith shares of a photograph's horizon the York evaluation scores (see ``PHOTO_ZENITH_WEIGHT``)
ZENITH_SHARES = np.round(np.arange(0.0, 1.0001, 0.05), 2)


def horizon_with_zenith_share(offsets: dict, share: float, width: int, height: int) -> np.ndarray:
    """The horizon of :func:`~topview.vp.lines.estimate_lines` rebuilt with another share of its height from
    the zenith's polar line (``extra["horizon_offsets_px"]``); either height alone where the other is missing."""
    from topview.vp.lines import horizon_at

    vp, polar = offsets["horizontal_vps"], offsets["zenith_polar"]
    offset = (vp if polar is None else polar if vp is None else (1 - share) * vp + share * polar) or 0.0
    return horizon_at(offset, offsets["direction"], width, height)


def zenith_share_cv(df: pd.DataFrame) -> pd.DataFrame:
    """Two-fold cross-validation of the zenith's share (even / odd images): the share with the best AUC against
    the horizon through YUD's labelled VPs on one half, scored on the other half against both truths."""
    df = df.assign(share=df["method"].str.rsplit(" ", n=1).str[-1].astype(float), half=df["image"] % 2)
    rows = []
    for half in (0, 1):
        train, test = df[df["half"] == half], df[df["half"] != half]
        best = train.groupby("share")["horizon_err_yud_vps"].agg(auc).idxmax()
        for share, name in ((best, "chosen on the other half"), (0.0, "horizontal VPs alone")):
            held = test[test["share"] == share]
            rows.append({"held_out": "odd" if half == 0 else "even", "share": share, "what": name,
                         "horizon_auc": auc(held["horizon_err"]),
                         "horizon_auc_yud_vps": auc(held["horizon_err_yud_vps"]), "images": len(held)})
    return pd.DataFrame(rows)


def zenith_polar(zenith, focal_px: float, principal_point) -> np.ndarray:
    """The horizon of a vertical VP: its polar line under K (the image of the plane orthogonal to the vertical)."""
    K = np.array([[focal_px, 0, principal_point[0]], [0, focal_px, principal_point[1]], [0, 0, 1.0]])
    Ki = np.linalg.inv(K)
    return Ki.T @ Ki @ np.append(np.asarray(zenith, float), 1.0)


def yud_vp_horizon(meta: dict) -> np.ndarray:
    """The horizon through the two horizontal VPs of York Urban's own labels (``yud_full_gt_joined.json``): a
    second ground truth beside ``gt_data.yml``'s. The two disagree: across the 102 images the yml horizon's
    offset from the image centre is 0.87 times this one's plus 5 px, so every method is scored against both.
    Why: the yml horizon is its zenith's polar line under f = 640 px (see :func:`zenith_polar`; within 0.11% of
    the image height on every image), where YUD's calibration says 674.9 px; a polar line's offset goes with f^2,
    and (640 / 674.9)^2 = 0.90."""
    vps = np.array(meta["vps_image_px_first3_orthogonal_then_yudplus_extra"][:3])
    a, b = (np.append(vps[j], 1.0) for j in range(3) if j != meta["vertical_index"])
    return np.cross(a, b)


def brno(methods, cnn) -> pd.DataFrame:
    root = DATA / "brnocompspeed"
    summary = json.loads((root / "derived_gt_summary.json").read_text())
    published = json.loads((root / "results_camera_calibrations.json").read_text())
    rows = []
    for session in sorted(summary):
        img = cv2.imread(str(root / "dataset" / session / "screen.png"))
        h, w = img.shape[:2]
        true = np.array(summary[session]["vp1_px_from_gt_laneDivLines"])
        cal = published[session]["dubska_bmvc14"]
        pp, v1, v2 = (np.array(cal[k]) for k in ("pp", "vp1", "vp2"))
        f = float(np.sqrt(max(-(v1 - pp) @ (v2 - pp), 1.0)))
        K = np.array([[f, 0, pp[0]], [0, f, pp[1]], [0, 0, 1]])
        candidates = {m: estimate(img, m, cnn=cnn).vp for m in methods if m not in ("tracks", "motion")}
        candidates["dubska_bmvc14 (published)"] = v1
        for method, vp in candidates.items():
            rows.append({"method": method, "session": session, "angle_deg": ray_angle_deg(vp, true, w, h),
                         "angle3d_deg": angle3d(vp, [true], K), "px": float(np.linalg.norm(vp - true))})
    df = pd.DataFrame(rows)
    return df.groupby("method").agg(median_deg=("angle_deg", "median"), mean_deg=("angle_deg", "mean"),
                                    median_3d_deg=("angle3d_deg", "median"), median_px=("px", "median"),
                                    views=("session", "count"))


def reference_spread(gt: pd.DataFrame, ref, w: int, h: int, n: int = 200) -> tuple[float, float, float]:
    """How far the track-fitted reference VP moves when its annotated tracks are resampled with replacement
    (bootstrap): the precision any estimate can be judged to against it. (median, 75th percentile) in degrees,
    and the median vertical move in pixels."""
    from topview.vp.tracks import estimate_tracks

    groups = [g for _, g in gt.groupby("track_id")]
    rng = np.random.default_rng(0)
    angles, dy = [], []
    for _ in range(n):
        pick = rng.integers(0, len(groups), len(groups))
        sample = pd.concat([groups[i].assign(track_id=j) for j, i in enumerate(pick)], ignore_index=True)
        g = estimate_tracks(sample, w, h, margin_frac=0.0, edge_cut=True)
        if g.confidence > 0:
            angles.append(ray_angle_deg(g.vp, ref, w, h))
            dy.append(abs(g.vp[1] - ref[1]))
    return float(np.median(angles)), float(np.percentile(angles, 75)), float(np.median(dy))


def jamcam(methods, cnn, detector: str = "yolox_nano") -> pd.DataFrame:
    from topview.detect import make_detector
    from topview.camera.view import clip_background
    from topview.io.mot import read_mot
    from topview.io.video import ClipReader
    from topview.pipeline import detect_and_track
    from topview.track import make_tracker
    from topview.vp.motion import FeatureTracer, pool_motion
    from topview.frame_edge import whole_boxes
    from topview.vp.tracks import estimate_tracks, pool_tracks

    root = DATA / "jamcam_labelled"
    rows = []
    for video in sorted((root / "videos").glob("*.mp4")):
        gt = read_mot(root / "mot_gt" / f"{video.stem}.txt")
        if gt.empty:
            continue
        frame = clip_background(video)  # as the pipeline calibrates
        h, w = frame.shape[:2]
        # human boxes are tight, so no margin below the trajectories' top is needed for the reference
        gt = gt.assign(**{"class": "car"})
        ref = estimate_tracks(gt, w, h, margin_frac=0.0, edge_cut=True).vp
        spread = reference_spread(gt, ref, w, h)
        # the same without the boxes cut by the frame's edge (vehicles entering or leaving the view)
        ref_whole = estimate_tracks(gt, w, h, margin_frac=0.0).vp
        cut = len(gt) - len(whole_boxes(gt, w, h))
        print(f"  {video.stem[-11:]}: reference VP {np.round(ref, 1).tolist()} from {gt['track_id'].nunique()} "
              f"annotated tracks; resampling the tracks moves it by {spread[0]:.1f} deg (median), {spread[1]:.1f} "
              f"deg (75th percentile), {spread[2]:.1f} px vertically (median); without the {cut} of {len(gt)} boxes "
              f"cut by the frame's edge: {np.round(ref_whole, 1).tolist()}, "
              f"{ray_angle_deg(ref_whole, ref, w, h):.1f} deg away")
        tracer = FeatureTracer()
        with ClipReader(video) as reader:
            tracks, _, _ = detect_and_track(reader, make_detector(detector), make_tracker("bytetrack"), tracer=tracer)
        motion = tracer.points()

        def row(method, g):
            return {"method": method, "clip": video.stem[-11:], "angle_deg": ray_angle_deg(g.vp, ref, w, h),
                    "dx_px": g.vp[0] - ref[0], "dy_px": g.vp[1] - ref[1],
                    "angle_whole_deg": ray_angle_deg(g.vp, ref_whole, w, h),
                    "vp": np.round(g.vp, 1).tolist(), "reference": np.round(ref, 1).tolist(),
                    "confidence": round(g.confidence, 2)}
        for method in methods:
            rows.append(row(method, estimate(frame, method, tracks=tracks, cnn=cnn, motion=motion)))
        if "auto" in methods:
            rows.append(row("auto without motion", estimate(frame, "auto", tracks=tracks, cnn=cnn)))
        # pooling over clips of one camera: the clip cut into two 5-second clips (a track crossing the cut becomes
        # two), each alone and both pooled (topview vp CLIP --pool CLIP2)
        cut = tracks["frame"].max() / 2
        halves = [tracks[tracks["frame"] <= cut], tracks[tracks["frame"] > cut]]
        motion_halves = [motion[motion["frame"] <= cut], motion[motion["frame"] > cut]]
        for name, t, m in (("auto, first 5 s", halves[0], motion_halves[0]),
                           ("auto, last 5 s", halves[1], motion_halves[1]),
                           ("auto, both pooled", pool_tracks(halves), pool_motion(halves, motion_halves))):
            if "auto" not in methods:
                break
            rows.append(row(name, estimate(frame, "auto", tracks=t, cnn=cnn, motion=m)))
    return pd.DataFrame(rows)


def synthetic(methods, cnn, n: int = 40) -> pd.DataFrame:
    from topview.synth.clip import camera_look
    from topview.synth.render import Renderer
    from topview.synth.scene import make_scene

    rows = []
    for k in range(n):
        weather = ("day", "night", "rain")[k % 3]
        scene = make_scene(900_000 + k, frames=60, weather=weather)
        cam = scene.camera
        states = np.stack([a.path.states()[59] for a in scene.agents])
        img = cv2.resize(Renderer(scene).render(states).image_bgr, (cam.width, cam.height),
                         interpolation=cv2.INTER_AREA)
        img = camera_look(img, weather, np.random.default_rng(k), ("", ""))
        true = cam.vanishing_point([0, 1, 0])
        for method in methods:
            if method in ("tracks", "motion"):  # stills
                continue
            g = estimate(img, method, cnn=cnn)
            err = (g.vp - true) / [cam.width, cam.height]
            rows.append({"method": method, "weather": weather, "angle_deg": ray_angle_deg(g.vp, true, *img.shape[1::-1]),
                         "norm_sq_err": float(np.mean(err ** 2))})
    df = pd.DataFrame(rows)
    return df.groupby(["method", "weather"]).agg(median_deg=("angle_deg", "median"),
                                                 normalised_mse=("norm_sq_err", "mean"), frames=("angle_deg", "count"))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--methods", nargs="+", default=["lines", "cnn", "tracks", "motion", "auto"])
    ap.add_argument("--only", nargs="+", default=["york", "brno", "jamcam", "synth"])
    ap.add_argument("--cnn-weights", type=Path, default=None,
                    help="the CNN's .pt (default: the shipped model), e.g. to compare a retrained one")
    args = ap.parse_args()
    from topview.vp.cnn import WEIGHTS, CnnVP

    weights = args.cnn_weights or WEIGHTS
    cnn = CnnVP(weights) if weights.exists() else None
    methods = [m for m in args.methods if m != "cnn" or cnn is not None]
    pd.set_option("display.width", 200)
    pd.set_option("display.float_format", "{:.3f}".format)
    if "york" in args.only:
        print("\n== York Urban: horizon AUC (error <= 0.25 of height) and road-VP angle to nearest true VP ==")
        table, cv = york(methods, cnn)
        print(table.to_string())
        if len(cv):
            print("\n  a photograph's horizon: the zenith's share of its height, two-fold cross-validated "
                  "(chosen against YUD's VP horizon)")
            print(cv.to_string(index=False))
    if "brno" in args.only:
        print("\n== BrnoCompSpeed sessions 0-3, screen.png only: road VP vs lane-line VP ==")
        print(brno(methods, cnn).to_string())
    if "jamcam" in args.only:
        print("\n== Labelled JamCam clips: road VP vs the VP of the annotated tracks ==")
        print(jamcam(methods, cnn).to_string(index=False))
    if "synth" in args.only:
        print("\n== Synthetic test scenes (unseen seeds): bottom-centre angle and normalised MSE ==")
        print(synthetic(methods, cnn).to_string())


if __name__ == "__main__":
    main()
