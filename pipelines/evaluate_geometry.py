"""Metric accuracy of the BEV: synthetic scenes, BrnoCompSpeed distance pairs, ETH/BIWI pedestrians.

    python pipelines/evaluate_geometry.py [--only synth brno eth pool] [--seeds 12] [--still-input-size 960]
        [--lens-k K] [--brno-perturb shift|blur] [--brno-width 352]

(iii) ETH/BIWI (seq_eth, seq_hotel): our automatic calibration from ``reference.png`` alone (line VPs; the scale from
the people our detector finds in it) against the metric truth: every annotated position of ``obsmat.txt`` is taken
to the image through ``H.txt`` (which maps (row, col, 1) pixels to metres) and back to the ground through our camera.
Two figures: pairwise distances between people annotated at the same instant (no alignment needed), and position
error after the best rigid fit of our BEV frame to the world frame (our origin and axes are the camera's, theirs
are arbitrary); the same again with the scale fitted to the truth, which isolates the VP / focal / tilt geometry.

(ii) BrnoCompSpeed sessions 0-3: our automatic calibration from the session's own screen.png alone (its line
segments, lane markings and the vehicles our detector finds in it; never the ground-truth lines) against every
``distanceMeasurement`` pair, beside the published Dubska BMVC14 calibration on the same pairs (their projector:
the road plane normal to VP3 at distance 10, times their scale) and the two bounds of the same file: their
calibration fitted to the ground truth (``dubska_optimal_calib``) and their VPs with only the scale fitted
(``dubska_optimal_scale``, beside our shape-only diagnostic below), the paper's manual mode with its scale fitted to
the truth (its best case), ours again with the lane width set to the Czech roads' 3.75 m instead of the 3.5 m
default, with the cars given a European fleet's size (KITTI's mean car) instead of 4.5 x 1.8 x 1.5 m, with both,
with the Czech broken-line standards given (the dashes' period as a length along the road), with all three, and a
diagnostic: ours with the focal length of the truth-fitted calibration, and another: ours with the one scale that
fits the truth best, which leaves only the shape (VP, horizon, focal length) to err, so that the rest of our error
is the camera height's. Those use the session's video_mask.png;
``topview camera STILL (no mask)`` is what the CLI and the pipeline give on the same still (its road users, its
own VP and lens check, no mask: none of our cameras has one), with the defaults and with the Czech dashes.
``--brno-width 352`` resamples each still (and its pairs' points) to JamCam's width first: the same views and truth
at the resolution our cameras have, where a pole is a few pixels long.
"""

from __future__ import annotations

import argparse
import json
from concurrent.futures import ProcessPoolExecutor
from functools import partial
from multiprocessing import get_context
from pathlib import Path

import cv2
import numpy as np
import pandas as pd

from topview.camera.calibrate import calibrate_metric, focal_from_vps, pick_vp2, state_distance_errors, unit_camera
from topview.camera.dashes import dashed_lines, pattern_duties
from topview.camera.focal_fit import calibrator, find_dashed_lines, refine_focal
from topview.camera.homography import paper_homography
from topview.camera.lanes import lane_marking_offsets
from topview.camera.lens import bounds, estimate_lens
from topview.camera.stability import focal_stability
from topview.camera.standards import ROAD_STANDARDS
from topview.frame_edge import cut_sides
from topview.vp.lines import detect_segments, estimate_lines
from topview.vp.types import ray_angle_deg

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT.parent / "shared" / "data"


def dubska_projector(vp1, vp2, pp):
    """Ground points as in the BrnoCompSpeed evaluation code (re-implemented)."""
    vp1, vp2, pp = (np.asarray(v, float) for v in (vp1, vp2, pp))
    f = np.sqrt(-np.dot(vp1 - pp, vp2 - pp))
    v1w, v2w, ppw = np.append(vp1, f), np.append(vp2, f), np.append(pp, 0)
    v3w = np.cross(v1w - ppw, v2w - ppw)
    vp3 = v3w[:2] / v3w[2] * f + pp
    n = np.append(vp3, f) - ppw
    plane = np.append(n / np.linalg.norm(n), 10.0)

    def project(p):
        d = np.append(p, f) - ppw
        t = -np.dot(plane, np.append(ppw, 1)) / np.dot(plane[:3], d)
        return ppw + t * d
    return project


def published_distances(calibration: dict, p1: np.ndarray, p2: np.ndarray) -> np.ndarray:
    """Ground distances of the pairs under one of ``results_camera_calibrations.json``'s calibrations."""
    project = dubska_projector(calibration["vp1"], calibration["vp2"], calibration["pp"])
    return np.array([calibration["scale"] * np.linalg.norm(project(a) - project(b)) for a, b in zip(p1, p2)])


#: the Czech road-marking standards (topview.camera.standards; `topview camera --road-standards CZ`,
#: geometry.road_standards: CZ): motorway lanes of 3.75 m (under the calibration fitted to the ground truth,
#: neighbouring markings of sessions 0-3 are 3.46-4.25 m apart, median 3.84 m, so the 3.5 m default is short on
#: these roads) and broken lines of 3 + 6, 6 + 12 and 1.5 + 1.5 m (there the dashes of sessions 0-2 measure 9.1, 3.1
#: and 17.5-17.8 m from start to start; not fitted here)
CZECH = ROAD_STANDARDS["CZ"]
CZECH_LANE_WIDTH_M = CZECH.lane_width_m
CZECH_DASHES_M = list(CZECH.dashes_m)
#: mean tight 3D box of KITTI's "Car" labels (Karlsruhe, 2011; length, width, height in m, as computed from its
#: training labels in public code), a European fleet's size: what a user of the Brno cameras would enter as
#: geometry.class_sizes_m. Under the truth-fitted camera the 18 cars our detector finds in the 12 frames fit the
#: default 4.5 x 1.8 x 1.5 m box at 0.89 x its size (median)
KITTI_CAR_M = (3.88, 1.63, 1.53)
#: the synthetic scenes' broken lines (topview/synth/render.py): lane lines 3 + 6 m, the centre line 4 + 5 m
SYNTH_DASHES_M = [(3.0, 6.0), (4.0, 5.0)]


def relative_errors(measured: np.ndarray, true: np.ndarray) -> np.ndarray:
    """|measured - true| / true, per pair."""
    return np.abs(measured - true) / true


def ground_distances(calibration, p1: np.ndarray, p2: np.ndarray) -> np.ndarray:
    """Ground distance between the image points p1[i] and p2[i] under a calibration (or homography)."""
    return np.linalg.norm(calibration.to_ground(p1) - calibration.to_ground(p2), axis=1)


def surveyed(calibration, geometry, seed: int, clicks_px: float = 1.0, points: int = 6):
    """Explicit mode as a surveyed camera would have it: ``points`` ground points spread over the road 5-40 m
    from the camera (farthest-point picks from a 12 x 12 grid of pixels, their ground from ``calibration``, the
    truth), each clicked ``clicks_px`` off in the image (Gaussian), through the manifest's explicit mode
    (:func:`topview.camera.select.surveyed_camera`: the pinhole camera fitted to the survey)."""
    from topview.camera.select import surveyed_camera
    from topview.io.manifest import CalibrationOverride

    w, h = calibration.camera.width, calibration.camera.height
    grid = np.stack(np.meshgrid(np.linspace(0.04, 0.96, 12) * w, np.linspace(0.04, 0.96, 12) * h), -1).reshape(-1, 2)
    ground = calibration.to_ground(grid)
    ok = np.isfinite(ground).all(1) & (np.hypot(*ground.T) > 5) & (np.hypot(*ground.T) < 40)
    grid, ground = grid[ok], ground[ok]
    picked = [int(np.argmin(np.hypot(*ground.T)))]
    for _ in range(points - 1):  # farthest-point sampling over the ground
        gap = np.min(np.linalg.norm(ground[:, None] - ground[picked][None], axis=2), axis=1)
        picked.append(int(np.argmax(gap)))
    clicked = grid[picked] + np.random.default_rng(seed).normal(0, clicks_px, (points, 2))
    survey = CalibrationOverride(mode="explicit", image_points=clicked.tolist(), ground_points=ground[picked].tolist())
    return surveyed_camera(survey, w, h, geometry)


def _manifest(still_input_size: int | None):
    """The project manifest, its detector run at ``still_input_size`` when given (``detector.input_size``)."""
    from topview.io.manifest import load_manifest

    manifest = load_manifest(ROOT / "data_manifest.yaml")
    if still_input_size:
        detector = manifest.detector.model_copy(update={"input_size": still_input_size})
        manifest = manifest.model_copy(update={"detector": detector})
    return manifest


#: how ``--brno-perturb`` changes each screen.png before anything sees it: half a pixel's shift (bilinear, edges
#: replicated) or a Gaussian blur of 0.5 px; neither moves the scene, so a robust calibration should not move
PERTURBATIONS = {
    "shift": lambda img: cv2.warpAffine(img, np.float32([[1, 0, 0.5], [0, 1, 0.5]]), img.shape[1::-1],
                                        flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE),
    "blur": lambda img: cv2.GaussianBlur(img, (0, 0), 0.5),
}


def _pct(x) -> str:
    """A stated error as a percentage, or "none" where the calibration states none (no size evidence)."""
    return "none" if x is None else f"{x:.1%}"


def _refined(cal) -> str:
    """", the broken lines against the other sizes take f to 2638 px": where topview.camera.focal_fit moved it."""
    fit = cal.evidence.get("focal_fit")
    return f", the broken lines against the other sizes take f to {cal.camera.focal_px:.0f} px" if fit else ""


def brno(still_input_size: int | None = None, perturb: str | None = None, width: int | None = None) -> pd.DataFrame:
    """``width``: each still (its mask and its pairs' points) resampled to this many pixels wide first, e.g. 352 for
    JamCam's resolution, where the zenith's segments are a few pixels long."""
    from topview.camera.select import calibrate_clip
    from topview.detect.still import road_users_in_still

    manifest = _manifest(still_input_size)
    root = DATA / "brnocompspeed"
    published = json.loads((root / "results_camera_calibrations.json").read_text())
    rows, coverage = [], []
    for session_dir in sorted((root / "dataset").glob("session[0-3]_*")):
        session = session_dir.name
        gt = json.loads((session_dir / "gt_data.json").read_text())
        img = cv2.imread(str(session_dir / "screen.png"))
        if perturb:
            img = PERTURBATIONS[perturb](img)
        mask = cv2.imread(str(session_dir / "video_mask.png"), cv2.IMREAD_GRAYSCALE)
        scale = width / img.shape[1] if width else 1.0  # image pixels a pixel of the dataset's 1080p frame is
        if width:
            size = (width, round(img.shape[0] * scale))
            img = cv2.resize(img, size, interpolation=cv2.INTER_AREA)
            mask = cv2.resize(mask, size, interpolation=cv2.INTER_NEAREST)
        h, w = img.shape[:2]
        lens_check = estimate_lens(img)  # the pipeline's lens check; these cameras are pinholes, none is corrected
        g = estimate_lines(img)
        vp2 = pick_vp2(g, w, h)
        zen = g.extra.get("zenith")
        cam1, ev = unit_camera(g.vp, g.horizon, w, h, vp2=vp2, zenith=zen)
        segments = detect_segments(img, mask)  # the lane markings' segments, under every camera tried below
        offsets = lane_marking_offsets(img, cam1, g.vp, ev["road_yaw_deg"], mask=mask, segments=segments)
        vehicles = road_users_in_still(img, manifest)
        dashed = find_dashed_lines(img, cam1, ev["road_yaw_deg"], g.vp, g.horizon, CZECH_DASHES_M, mask=mask)
        # ours from this frame's evidence, with the defaults or with what a user of these cameras would enter
        ours_with = partial(calibrate_metric, g.vp, g.horizon, w, h, tracks=vehicles, vp2=vp2,
                            lane_offsets_unit=offsets, zenith=zen)
        cal = ours_with()
        # how far the focal length moves when the still is resampled by half a pixel (the pipeline's check)
        stability = focal_stability(img, g.vp, cal.camera.focal_px, cal.camera.tilt_deg, ev["focal_source"])
        state_distance_errors(cal, stability.ratio)  # as the pipeline states them (topview.camera.select)
        dub = published[session]["dubska_bmvc14"]
        pairs = gt["distanceMeasurement"]
        p1_gt = np.array([np.asarray(p["p1"], float)[:2] / p["p1"][2] for p in pairs])  # in the dataset's pixels
        p2_gt = np.array([np.asarray(p["p2"], float)[:2] / p["p2"][2] for p in pairs])
        p1, p2 = p1_gt * scale, p2_gt * scale
        true = np.array([p["distance"] for p in pairs])
        ours = ground_distances(cal, p1, p2)
        local_cars = {"car": KITTI_CAR_M}
        ours_lane = ground_distances(ours_with(lane_width_m=CZECH_LANE_WIDTH_M), p1, p2)
        ours_car = ground_distances(ours_with(class_sizes=local_cars), p1, p2)
        ours_both = ground_distances(ours_with(class_sizes=local_cars, lane_width_m=CZECH_LANE_WIDTH_M), p1, p2)

        def czech(**given):
            """Ours with the Czech broken lines given, as the pipeline calibrates with them: where the lines and the
            other sizes disagree, at the focal length that makes them agree (topview.camera.focal_fit)"""
            c = ours_with(dashed_lines=dashed, dash_patterns=CZECH_DASHES_M, **given)
            state_distance_errors(c, stability.ratio)  # the same zenith, so the same focal length
            return refine_focal(c, calibrator(img, g.vp, g.horizon, w, h, dashed, CZECH_DASHES_M, vehicles,
                                              lane_segments=segments, mask=mask, **given))

        cal_dash = czech()
        ours_dash = ground_distances(cal_dash, p1, p2)
        ours_local = ground_distances(czech(class_sizes=local_cars, lane_width_m=CZECH_LANE_WIDTH_M), p1, p2)
        ours_cz = ground_distances(czech(lane_width_m=CZECH_LANE_WIDTH_M), p1, p2)  # geometry.road_standards: CZ
        # what `topview camera screen.png` gives: the pipeline's own calibration (auto VP, lens check), with the
        # still's road users but without the dataset's mask, which no camera of ours comes with
        cli, _ = calibrate_clip(img, vehicles, None, mode="metric")
        cli_dash, _ = calibrate_clip(img, vehicles, None, mode="metric", dash_patterns=CZECH_DASHES_M)
        cli_cz, _ = calibrate_clip(img, vehicles, None, mode="metric", dash_patterns=CZECH_DASHES_M,
                                   lane_width_m=CZECH_LANE_WIDTH_M)  # `topview camera --road-standards CZ`
        ours_cli, ours_cli_dash, ours_cli_cz = (ground_distances(c, p1, p2) for c in (cli, cli_dash, cli_cz))
        theirs = published_distances(dub, p1_gt, p2_gt)
        # the bounds the issue quotes: the calibration fitted to the ground truth (VPs and scale), and the published
        # VPs with only the scale fitted (beside our shape-only diagnostic below)
        fitted = published_distances(published[session]["dubska_optimal_calib"], p1_gt, p2_gt)
        their_shape = published_distances(published[session]["dubska_optimal_scale"], p1_gt, p2_gt)
        along = np.array([bool(p["toVP1"]) for p in pairs])
        # the paper's manual mode has no metric scale: give it the one scale that fits the truth best (its best case)
        paper = paper_homography(g.vp, w, h)
        d_paper = ground_distances(paper, p1, p2)
        d_paper *= np.median(true / d_paper)
        # diagnostic, not a method: our VP, horizon and lane scale with the focal length of the calibration fitted
        # to the ground truth (dubska_optimal_calib), to show how much of our error is the focal length
        opt = published[session]["dubska_optimal_calib"]
        f_opt = focal_from_vps(np.multiply(opt["vp1"], scale), np.multiply(opt["vp2"], scale), w, h)
        cam_f, ev_f = unit_camera(g.vp, g.horizon, w, h, focal_px=f_opt)
        cal_f_offsets = lane_marking_offsets(img, cam_f, g.vp, ev_f["road_yaw_deg"], mask=mask, segments=segments)
        cal_f = calibrate_metric(g.vp, g.horizon, w, h, tracks=vehicles, focal_px=f_opt,
                                 lane_offsets_unit=cal_f_offsets)
        d_f = ground_distances(cal_f, p1, p2)
        dashed_f = dashed_lines(img, cam_f, g.vp, ev_f["road_yaw_deg"], pattern_duties(CZECH_DASHES_M), mask=mask)
        cal_fd = calibrate_metric(g.vp, g.horizon, w, h, tracks=vehicles, focal_px=f_opt,
                                  lane_offsets_unit=cal_f_offsets, dashed_lines=dashed_f, dash_patterns=CZECH_DASHES_M)
        d_fd = ground_distances(cal_fd, p1, p2)
        # diagnostic: ours with the one scale that fits the truth best, i.e. only the shape (VP, horizon, focal
        # length) left to err; the rest of our error is the camera height
        best_scale = float(np.median(true / ours))
        shape_only = ours * best_scale
        # are calibration.json's stated errors honest? the log of the scale that fits the truth, in units of them:
        # over all pairs against scale_rel_error (the size evidence alone), and over the pairs along and across
        # the road against along_road_rel_error and across_road_rel_error (the focal length's share added)
        def log_fit(d, pick=slice(None)):
            return abs(np.log(np.median(true[pick] / d[pick])))

        def in_stated(d, c, key, pick=slice(None)):
            """The log of the scale that fits the truth in units of the stated error ``key`` (NaN where the
            calibration states none: a view with no size evidence)"""
            return log_fit(d, pick) / c.evidence[key] if c.evidence.get(key) else np.nan

        coverage.append({"session": session,
                         "defaults: scale_rel_error": in_stated(ours, cal, "scale_rel_error"),
                         "defaults: along_road_rel_error": in_stated(ours, cal, "along_road_rel_error", along),
                         "defaults: across_road_rel_error": in_stated(ours, cal, "across_road_rel_error", ~along),
                         "Czech lane dashes: scale_rel_error": in_stated(ours_dash, cal_dash, "scale_rel_error"),
                         "Czech lane dashes: along_road_rel_error": in_stated(ours_dash, cal_dash,
                                                                              "along_road_rel_error", along),
                         "Czech lane dashes: across_road_rel_error": in_stated(ours_dash, cal_dash,
                                                                               "across_road_rel_error", ~along)})
        for name, est in (("topview metric (auto)", ours),
                          (f"topview metric (auto), lane width {CZECH_LANE_WIDTH_M:g} m", ours_lane),
                          ("topview metric (auto), KITTI car size", ours_car),
                          ("topview metric (auto), Czech lane dashes", ours_dash),
                          (f"topview metric (auto), Czech lane dashes + lane width {CZECH_LANE_WIDTH_M:g} m + "
                           "KITTI car size", ours_local),
                          (f"topview metric (auto), KITTI car size + lane width {CZECH_LANE_WIDTH_M:g} m", ours_both),
                          ("topview camera STILL (no mask)", ours_cli),
                          ("topview camera STILL (no mask), Czech lane dashes", ours_cli_dash),
                          ("topview camera STILL (no mask), --road-standards CZ", ours_cli_cz),
                          ("topview metric (auto), road_standards CZ (Czech lane dashes + lane width "
                           f"{CZECH_LANE_WIDTH_M:g} m)", ours_cz),
                          ("dubska_bmvc14 (published)", theirs),
                          ("dubska_optimal_calib (fitted to the ground truth, published)", fitted),
                          ("dubska_optimal_scale (their VPs, the scale fitted to the ground truth)", their_shape),
                          ("paper z=1 x=0, scale fitted to truth", d_paper),
                          ("diagnostic: ours with the truth-fitted focal length", d_f),
                          ("diagnostic: ours with the truth-fitted focal length, Czech lane dashes", d_fd),
                          ("diagnostic: ours with the scale fitted to truth (shape only)", shape_only)):
            rows.append(pd.DataFrame({"method": name, "session": session, "along_road": along,
                                      "focal_stable": stability.stable, "rel_err": relative_errors(est, true)}))
        print(f"  {session}: f={cal.camera.focal_px:.0f}px ({ev['focal_source']}; truth-fitted {f_opt:.0f} px), "
              f"h={cal.camera.height_m:.2f} m "
              f"({cal.evidence['scale_source']}), lens k {lens_check.k:+.2f} ({'would be corrected' if lens_check.applied else 'pinhole'}), "
              f"mean err ours {relative_errors(ours, true).mean():.1%} "
              f"(with the Czech lane dashes {relative_errors(ours_dash, true).mean():.1%}"
              f"{_refined(cal_dash)}), Dubska {relative_errors(theirs, true).mean():.1%}; `topview camera` (no mask) "
              f"{relative_errors(ours_cli, true).mean():.1%} (with the dashes "
              f"{relative_errors(ours_cli_dash, true).mean():.1%}); the scale that fits the truth is "
              f"{best_scale:.2f}x ours (with it {relative_errors(shape_only, true).mean():.1%}; our scale's stated "
              f"error {_pct(cal.evidence['scale_rel_error'])}, along / across the road "
              f"{_pct(cal.evidence['along_road_rel_error'])} / {_pct(cal.evidence['across_road_rel_error'])}); "
              f"{stability.describe()}")
    df = pd.concat(rows, ignore_index=True)
    z = pd.DataFrame(coverage).set_index("session")
    print("  calibration.json's stated errors against the scale that fits the truth: views within 1 / 2 / 3 "
          "stated errors (a normal error would put 68% / 95% / 99.7% there): " + "; ".join(
              f"{c} {(z[c] < 1).sum()} / {(z[c] < 2).sum()} / {(z[c] < 3).sum()} of {len(z)}" for c in z.columns))
    ours_rows = df[df["method"].isin(["topview metric (auto)", "topview metric (auto), Czech lane dashes"])]
    by_stability = ours_rows.groupby(["method", "focal_stable"]).agg(
        views=("session", "nunique"), pairs=("rel_err", "count"), mean_rel_err=("rel_err", "mean"),
        median_rel_err=("rel_err", "median"))
    print("  by the focal length's stability under resampling (calibration.json's stability.stable):")
    print("  " + by_stability.to_string().replace("\n", "\n  "))
    out = df.groupby("method").agg(mean_rel_err=("rel_err", "mean"), median_rel_err=("rel_err", "median"),
                                   pairs=("rel_err", "count"))
    out["mean_along_road"] = df[df["along_road"]].groupby("method")["rel_err"].mean()
    out["mean_across_road"] = df[~df["along_road"]].groupby("method")["rel_err"].mean()
    return out


def _align(src: np.ndarray, dst: np.ndarray, scale: bool):
    """The least-squares rotation (reflection allowed: a world frame's handedness is a convention), translation
    and, when asked, scale taking ``src`` onto ``dst``, as a function of points."""
    ms, md = src.mean(0), dst.mean(0)
    u, sv, vt = np.linalg.svd((src - ms).T @ (dst - md))
    k = sv.sum() / ((src - ms) ** 2).sum() if scale else 1.0
    return lambda p: (p - ms) @ (u @ vt) * k + md


def eth(max_pairs: int = 20000, still_input_size: int | None = None) -> pd.DataFrame:
    from topview.detect.still import road_users_in_still

    manifest = _manifest(still_input_size)
    rows, summary = [], []
    for seq in ("seq_eth", "seq_hotel"):
        root = DATA / "opentraj_eth" / seq
        img = cv2.imread(str(root / "reference.png"))
        h, w = img.shape[:2]
        people = road_users_in_still(img, manifest)
        if people is None:
            people = pd.DataFrame(columns=["frame", "track_id", "class", "x1", "y1", "x2", "y2"])
        lens_check = estimate_lens(img)
        print(f"  {seq}: lens k {lens_check.k:+.2f} ({'would be corrected' if lens_check.applied else 'pinhole'}: "
              f"{lens_check.reason})")
        g = estimate_lines(img)
        vp2, zen = pick_vp2(g, w, h), g.extra.get("zenith")
        cal = calibrate_metric(g.vp, g.horizon, w, h, tracks=people, vp2=vp2, zenith=zen)
        stability = focal_stability(img, g.vp, cal.camera.focal_px, cal.camera.tilt_deg, cal.evidence["focal_source"])
        state_distance_errors(cal, stability.ratio)  # as the pipeline states them
        H = np.loadtxt(root / "H.txt")
        obs = np.loadtxt(root / "obsmat.txt")
        world = obs[:, [2, 4]]
        rc = np.column_stack([world, np.ones(len(world))]) @ np.linalg.inv(H).T
        px = rc[:, [1, 0]] / rc[:, 2:3]  # (row, col) -> (x, y)
        ours = cal.to_ground(px)
        ok = np.isfinite(ours).all(1) & (np.abs(ours) < 1e4).all(1)
        # pairs of people annotated at the same instant: one self-merge on the frame number
        rows_f = pd.DataFrame({"frame": obs[:, 0], "i": np.arange(len(obs))})
        pairs = rows_f.merge(rows_f, on="frame", suffixes=("", "_b"))
        pairs = pairs[pairs["i"] < pairs["i_b"]]
        i, j = pairs["i"].to_numpy(), pairs["i_b"].to_numpy()
        keep = ok[i] & ok[j]
        i, j = i[keep], j[keep]
        if len(i) > max_pairs:
            pick = np.random.default_rng(0).choice(len(i), max_pairs, replace=False)
            i, j = i[pick], j[pick]
        true_d = np.linalg.norm(world[i] - world[j], axis=1)
        if ok.sum() < 3:
            rows.append({"sequence": seq, "method": "topview metric (auto)", "pairs": 0,
                         "points_on_ground": f"{ok.mean():.0%}"})
            summary.append(f"  {seq}: our horizon {np.round(g.horizon, 3).tolist()} crosses the annotated area: "
                           f"{ok.mean():.0%} of the truth points map to the ground")
            continue
        for name, est in (("topview metric (auto)", ours),
                          ("topview geometry, scale fitted to truth", None)):
            if est is None:
                est = np.full_like(ours, np.nan)
                est[ok] = _align(ours[ok], world[ok], scale=True)(ours[ok])
                aligned = est
            else:
                aligned = np.full_like(ours, np.nan)
                aligned[ok] = _align(ours[ok], world[ok], scale=False)(ours[ok])
            d = np.linalg.norm(est[i] - est[j], axis=1)
            pos_err = np.linalg.norm(aligned[ok] - world[ok], axis=1)
            rel = np.abs(d - true_d) / np.maximum(true_d, 0.5)
            rows.append({"sequence": seq, "method": name, "pairs": len(i), "pair_median_rel_err": np.median(rel),
                         "pair_mean_rel_err": rel.mean(), "position_median_m": np.median(pos_err),
                         "position_p95_m": np.percentile(pos_err, 95), "points_on_ground": f"{ok.mean():.0%}"})
        # the stated errors against the truth, out of the sample they were set on: the scale that fits the pairs
        # that run along the walkway's VP direction (within 30 deg, in our ground frame) and across it
        ev = cal.evidence
        sep = ours[j] - ours[i]
        yaw = np.radians(ev["road_yaw_deg"])
        cos = np.abs(sep @ [np.sin(yaw), np.cos(yaw)]) / np.maximum(np.linalg.norm(sep, axis=1), 1e-9)
        for label, pick, key in (("along", cos > np.cos(np.radians(30)), "along_road_rel_error"),
                                 ("across", cos < np.sin(np.radians(30)), "across_road_rel_error")):
            fit = np.log(np.median(true_d[pick] / np.linalg.norm(sep[pick], axis=1)))
            summary.append(f"  {seq}: {label} the VP direction ({pick.sum()} pairs) the scale that fits the truth is "
                           f"{np.exp(fit):.2f}x ours, {abs(fit) / ev[key]:.1f} stated errors ({key} {ev[key]:.1%}; "
                           f"focal {ev['focal_rel_error']:.1%}, scale {ev['scale_rel_error']:.1%})"
                           if ev.get(key) else f"  {seq}: no stated {key}")
        summary.append(f"  {seq}: {len(people)} road users detected ({', '.join(sorted(set(people['class'])))}), "
                       f"f={cal.camera.focal_px:.0f}px ({cal.evidence['focal_source']}), tilt "
                       f"{cal.camera.tilt_deg:.1f} deg, h={cal.camera.height_m:.2f} m ({cal.evidence['scale_source']})"
                       f"; {survey_camera_of(px, world, w, h)}")
    print("\n".join(summary))
    return pd.DataFrame(rows).set_index(["sequence", "method"])


def survey_camera_of(px: np.ndarray, world: np.ndarray, w: int, h: int, points: int = 300) -> str:
    """The truth's homography read as a survey (explicit mode's pinhole fit to a sample of its points): the true
    camera, where it is a centred pinhole, to set beside ours."""
    from topview.camera.survey import fit_survey

    pick = np.random.default_rng(0).choice(len(px), min(points, len(px)), replace=False)
    fit = fit_survey(px[pick], world[pick], w, h)
    if fit is None:
        return "H.txt fits no pinhole with its principal point at the centre and square pixels"
    c = fit.camera
    return (f"H.txt as a survey: f={c.focal_px:.0f}px, tilt {c.tilt_deg:.1f} deg, h={c.height_m:.2f} m, roll "
            f"{c.roll_deg:.1f} deg ({fit.rms_px:.2f} px RMS)")


def _through_lens(lens, frame: np.ndarray, tracks: pd.DataFrame, corners_px: np.ndarray
                  ) -> tuple[np.ndarray, pd.DataFrame]:
    """A pinhole scene as ``lens`` would show it: the frame resampled, and each box replaced by the box of its
    object's outline through the lens (the 12 edges of its 3D box, ``corners_px`` (N, 8, 2), sampled and kept
    inside its visible pinhole box, then distorted)."""
    edges = [(0, 1), (1, 2), (2, 3), (3, 0), (4, 5), (5, 6), (6, 7), (7, 4), (0, 4), (1, 5), (2, 6), (3, 7)]
    t = np.linspace(0, 1, 9)[None, None, :, None]
    a = corners_px[:, [e[0] for e in edges]][:, :, None]
    b = corners_px[:, [e[1] for e in edges]][:, :, None]
    pts = (a + (b - a) * t).reshape(len(tracks), -1, 2)
    box = tracks[["x1", "y1", "x2", "y2"]].to_numpy(float)
    pts = np.clip(pts, box[:, None, :2], box[:, None, 2:])
    out = tracks.copy()
    out[["x1", "y1", "x2", "y2"]] = bounds(lens.pinhole_to_frame(pts.reshape(-1, 2)).reshape(pts.shape))
    return lens.distort_pinhole_image(frame), out


def detector_like_boxes(objects: pd.DataFrame, width: int, height: int, rng, jitter: float = 0.02) -> np.ndarray:
    """The true boxes as a detector gives them: each side jittered by ``jitter`` of the box's size, a side the
    frame's edge cuts jittered about the object's full extent beyond it (``amodal_*``) and every box clipped to
    the frame, as the ONNX detector clips. So a cut side stays on the edge, as it does on real footage (the
    YOLOX boxes of the labelled JamCam clips end 0-2 px from the frame's edge), not a jitter inside it, where it
    would pass for the road user's own outline."""
    boxes = objects[["x1", "y1", "x2", "y2"]].to_numpy(float)
    amodal = objects[["amodal_x1", "amodal_y1", "amodal_x2", "amodal_y2"]].to_numpy(float)
    cut = cut_sides(boxes, width, height, border_px=0.5) & np.isfinite(amodal)  # the renderer clips to the edge
    wh = np.tile(boxes[:, 2:] - boxes[:, :2], 2)
    noisy = np.where(cut, amodal, boxes) + rng.normal(0, jitter, boxes.shape) * wh
    return np.clip(noisy, 0, [width, height, width, height])


def render_scenes(out_dir: Path, seeds: int, frames: int) -> tuple[list, list[str]]:
    """The evaluation's synthetic scenes (seeds 500, 501, ...; day, night, rain in turn), each clip rendered in a
    fresh process: x264 through PyAV encodes the same frames to slightly different bytes on later calls in one
    process (seen here: frames 5-7 of a clip differ by up to 67 grey levels), which moved the tables by 0.1 m
    between runs; a first encode in a process is reproducible. Returns the clips and their weathers."""
    from topview.synth import synth

    weathers = [("day", "night", "rain")[k % 3] for k in range(seeds)]
    with ProcessPoolExecutor(2, mp_context=get_context("spawn"), max_tasks_per_child=1) as pool:
        clips = list(pool.map(synth, [out_dir / str(k) for k in range(seeds)], [500 + k for k in range(seeds)],
                              [frames] * seeds, [(352, 288)] * seeds, weathers))
    return clips, weathers


def detector_like_tracks(objects: pd.DataFrame, camera: dict, k: int) -> pd.DataFrame:
    """A scene's truth objects as a tracker's Tracks: the true ids, boxes as a detector gives them
    (:func:`detector_like_boxes`, seeded by the scene's index ``k``)."""
    tracks = objects.rename(columns={"object_id": "track_id"})[["frame", "t_s", "track_id", "class"]].copy()
    tracks[["x1", "y1", "x2", "y2"]] = detector_like_boxes(objects, camera["width"], camera["height"],
                                                           np.random.default_rng(k))
    return tracks


def synthetic(seeds: int, frames: int = 100,
              lens_k: float = 0.0) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    """BEV position, pairwise-distance and ground-speed errors on synthetic scenes, per camera mode.

    The ground-truth boxes (2% corner jitter) are the tracks, so the figures isolate the geometry from detection.
    ``lens_k``: the scenes seen through a division-model lens (``topview/camera/lens.py``; < 0 barrel), to
    measure the automatic lens correction against the pinhole calibration of the same distorted views.
    """
    import tempfile

    from topview.camera.calibrate import Calibration
    from topview.camera.lens import DivisionLens
    from topview.camera.pinhole import PinholeCamera
    from topview.camera.select import calibrate_clip
    from topview.geometry.observations import build_observations
    from topview.camera.view import clip_background
    from topview.vp import estimate
    from topview.vp.motion import trace_clip
    from topview.vp.tracks import estimate_tracks

    rows, pair_rows, vp_rows, speed_cover, stated_speed_errors, true_camera_speed_scale = [], [], [], [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        clips, weathers = render_scenes(Path(tmp), seeds, frames)
        for k, (clip, weather) in enumerate(zip(clips, weathers)):
            truth = json.loads(clip.truth_json.read_text())
            objects = pd.read_parquet(clip.objects)
            c = truth["camera"]
            tracks = detector_like_tracks(objects, c, k)
            frame = clip_background(clip.video)  # as the pipeline calibrates
            motion = trace_clip(clip.video, tracks=tracks)  # features seeded in the boxes, as the pipeline does
            lens, size, scale = None, (c["width"], c["height"]), 1.0
            if lens_k:
                lens = DivisionLens(lens_k, c["width"], c["height"])
                corners = np.stack(objects["corners_px"].to_numpy()).reshape(-1, 8, 2)
                frame, tracks = _through_lens(lens, frame, tracks, corners)
                xy = lens.pinhole_to_frame(motion[["x", "y"]].to_numpy(float))
                motion = motion.assign(x=xy[:, 0], y=xy[:, 1])
                size, scale = lens.canvas_size, lens.pinhole_scale
            metric, geometry = calibrate_clip(frame, tracks, mode="metric", motion=motion)
            boxes_only, boxes_geometry = calibrate_clip(frame, tracks, mode="metric")
            dashed, _ = calibrate_clip(frame, tracks, mode="metric", motion=motion, dash_patterns=SYNTH_DASHES_M)
            # the true camera on the canvas (the lens' own, when there is one)
            oracle = Calibration(PinholeCamera(*size, c["focal_px"] * scale, c["height_m"], c["tilt_deg"], 0.0,
                                               c["roll_deg"]), "oracle", 1.0, {"road_yaw_deg": -c["yaw_deg"]}, lens)
            paper, _ = calibrate_clip(frame, tracks, mode="paper")
            # (name, calibration, the x of the road VP it was built with: Algorithm 1's reference)
            modes = [("metric (automatic)", metric, geometry.vp[0]),
                     ("metric (automatic), without the motion VP", boxes_only, boxes_geometry.vp[0]),
                     ("metric (automatic), the scenes' lane dashes given", dashed, geometry.vp[0]),
                     ("metric, true camera (upper bound)", oracle, geometry.vp[0]),
                     ("paper z=1 x=0, scale fitted to truth", paper, geometry.vp[0])]
            if not lens_k:  # a surveyed camera (the truth's frame is the survey's: no alignment needed)
                modes.insert(4, ("explicit, 6 surveyed points (1 px click error)", surveyed(oracle, geometry, k),
                                 geometry.vp[0]))
            if lens_k:
                pinhole, pinhole_geometry = calibrate_clip(frame, tracks, mode="metric", lens="off")
                modes.insert(1, ("metric (automatic), lens correction off", pinhole, pinhole_geometry.vp[0]))
            t_xy = objects[["bev_x_m", "bev_y_m"]].to_numpy()
            dist = np.hypot(t_xy[:, 0], t_xy[:, 1])
            for name, cal, vp_x in modes:
                obs = build_observations(tracks, cal, truth["fps"], float(vp_x))
                obs = obs.set_index(["frame", "track_id"]).loc[list(zip(objects["frame"], objects["object_id"]))]
                # (a surveyed camera's places in the survey's frame, which is the truth's here)
                est = obs[["survey_x_m", "survey_y_m"] if "survey_x_m" in obs else ["x_m", "y_m"]].to_numpy()
                if name.startswith("paper"):
                    # the paper's BEV has no metric scale: give it the best similarity fit to the truth
                    ok = np.isfinite(est).all(1) & (dist < 40)
                    est = _align(est[ok], t_xy[ok], scale=True)(est)
                err = np.hypot(*(est - t_xy).T)
                if cal is metric:
                    seed_median = np.median(err[dist < 40])
                if cal is boxes_only:
                    boxes_median = np.median(err[dist < 40])
                if cal is dashed:
                    dashed_median = np.median(err[dist < 40])
                # ground speed against the renderer's (the paper's BEV has no metric scale: no speed)
                speed = obs["speed_mps"].to_numpy(float) if not name.startswith("paper") else np.nan
                true_v = objects["speed_mps"].to_numpy(float)
                moving = (true_v > 0.5) & np.isfinite(speed) & (dist < 40)
                # the log of the scene's speed scale (measured over true), moving road users within 40 m
                speed_scale = np.log(np.median(speed[moving] / true_v[moving])) if moving.any() else np.nan
                if name.startswith("metric, true camera") and moving.any():  # the speed measurement's own share
                    true_camera_speed_scale.append(speed_scale)
                if cal is metric:  # is each speed's stated error honest? the scene's speed scale in units of it
                    stated = obs["speed_rel_error"].to_numpy(float)[moving]
                    stated_speed_errors.append(np.median(stated) if moving.any() else np.nan)
                    speed_cover.append(abs(speed_scale) / np.median(stated) if moving.any()
                                       and np.isfinite(stated).all() else np.nan)
                rows.append(pd.DataFrame({"mode": name, "seed": 500 + k, "distance_m": dist, "error_m": err,
                                          "true_speed_mps": true_v, "speed_mps": speed,
                                          "stationary": obs["stationary"].to_numpy(bool)}))
                # pairwise distances between objects in the same frame, both within 40 m
                near = objects.assign(ex=est[:, 0], ey=est[:, 1])[dist < 40]
                for f, grp in near.groupby("frame"):
                    if len(grp) < 2 or f % 10:
                        continue
                    i, j = np.triu_indices(len(grp), 1)
                    td = np.hypot(grp["bev_x_m"].to_numpy()[i] - grp["bev_x_m"].to_numpy()[j],
                                  grp["bev_y_m"].to_numpy()[i] - grp["bev_y_m"].to_numpy()[j])
                    ed = np.hypot(grp["ex"].to_numpy()[i] - grp["ex"].to_numpy()[j],
                                  grp["ey"].to_numpy()[i] - grp["ey"].to_numpy()[j])
                    pair_rows.append(pd.DataFrame({"mode": name, "abs_err_m": np.abs(ed - td),
                                                   "rel_err": np.abs(ed - td) / np.maximum(td, 0.5)}))
            def vp_error(vp):  # the true road VP is a pinhole's: with a lens, the canvas is another image
                return ray_angle_deg(vp, truth["vp_road_px"], *size) if not lens_k else float("nan")

            if not lens_k:  # each VP estimator on this clip, against the true road VP
                vps = {"auto (the metric camera's)": geometry.vp, "lines": estimate(frame, "lines").vp,
                       "tracks": estimate(frame, "tracks", tracks=tracks).vp,
                       "tracks, edge-cut boxes kept": estimate_tracks(tracks, *size, edge_cut=True).vp,
                       "motion": estimate(frame, "motion", tracks=tracks, motion=motion)}
                vps["motion"] = vps["motion"].vp if vps["motion"].confidence > 0 else None
                vp_rows += [{"method": m, "seed": 500 + k, "angle_deg": np.nan if v is None else vp_error(v)}
                            for m, v in vps.items()]
            found = metric.evidence.get("lens_estimate") or {}
            if "motion" in geometry.extra:
                print(f"    motion VP {np.round(geometry.extra['motion']['vp'], 1).tolist()} (confidence "
                      f"{geometry.extra['motion']['confidence']:.2f}), line VPs "
                      f"{np.round(geometry.extra['lines_result'].extra.get('vps', []), 1).tolist()}, chosen "
                      f"{np.round(geometry.vp, 1).tolist()}, true {np.round(truth['vp_road_px'], 1).tolist()}")
            print(f"  seed {500 + k} ({weather}): lens k {found.get('k')} ({'applied' if metric.lens else 'not applied'}"
                  f"; true {lens_k:g}), "
                  f"f {metric.camera.focal_px / (metric.lens.pinhole_scale if metric.lens else 1):.0f} px (true {c['focal_px']:.0f}), "
                  f"height {metric.camera.height_m:.1f} m (true {c['height_m']:.1f}), tilt "
                  f"{metric.camera.tilt_deg:.1f} deg (true {c['tilt_deg']:.1f}), "
                  f"median within 40 m {seed_median:.2f} m (without the motion VP {boxes_median:.2f} m; VP "
                  f"{vp_error(geometry.vp):.2f} deg vs {vp_error(boxes_geometry.vp):.2f}); "
                  f"{metric.evidence['focal_source']} (focal length "
                  f"{metric.evidence['stability']['focal_ratio']:.2f}x under resampling); "
                  f"{metric.evidence['scale_source']}; with the lane dashes "
                  f"{dashed_median:.2f} m, height {dashed.camera.height_m:.1f} m"
                  f"{' (no dashes found)' if 'dashes' not in dashed.evidence['scale_source'] else ''}")
    cover = np.array(speed_cover)
    print(f"  tracks.parquet's speed_rel_error against the scale of the measured over the true speeds (moving, "
          f"within 40 m), metric mode: scenes within 1 / 2 / 3 stated errors {(cover < 1).sum()} / "
          f"{(cover < 2).sum()} / {(cover < 3).sum()} of {np.isfinite(cover).sum()} (a normal error: 68% / 95% / "
          f"99.7%); median stated {np.nanmedian(stated_speed_errors):.1%}; it states the calibration's share: "
          f"under the true camera the speed scale is off by {np.median(np.abs(true_camera_speed_scale)):.1%} in "
          f"the median scene (signed, median {np.median(true_camera_speed_scale):+.1%}, from "
          f"{np.min(true_camera_speed_scale):+.1%} to {np.max(true_camera_speed_scale):+.1%}: the speed "
          "measurement's own error)")
    if vp_rows:
        vp = pd.DataFrame(vp_rows).groupby("method", sort=False)["angle_deg"]
        print("  road VP error (deg at the bottom centre) over the clips, per estimator (motion: where it found one):")
        print(pd.DataFrame({"median": vp.median(), "mean": vp.mean(), "max": vp.max(), "found": vp.count()})
              .round(2).to_string())
    df = pd.concat(rows, ignore_index=True)
    df["range"] = pd.cut(df["distance_m"], [0, 20, 40, 80, 1000], labels=["0-20 m", "20-40 m", "40-80 m", ">80 m"])
    table = df.groupby(["mode", "range"], observed=True)["error_m"].agg(
        median="median", p95=lambda e: np.nanpercentile(e, 95), n="count").unstack("range")
    pairs = pd.concat(pair_rows, ignore_index=True).groupby("mode").agg(pair_median_abs_err_m=("abs_err_m", "median"),
                                                        pair_median_rel_err=("rel_err", "median"))
    within40 = df[df["distance_m"] < 40].groupby("mode")["error_m"].median().rename("median_error_within_40m")
    return table, pd.concat([within40, pairs], axis=1), speed_table(df), stationary_table(df)


def pooled(seeds: int, clips: int = 3, frames: int = 250) -> tuple[pd.DataFrame, pd.DataFrame]:
    """What pooling a camera's clips (``topview camera CLIP --pool ...``) gains: each scene rendered for
    ``clips`` x ``frames`` frames and cut into that many clips of one view (tracks and frame numbers apart, as
    :func:`~topview.vp.tracks.pool_tracks` keeps them); every clip's positions under its own calibration and under
    the one of all its camera's clips pooled, against the truth. Both from the whole render's background and
    without the motion VP (which changes nothing on these scenes, see :func:`synthetic`), so the difference is the
    pooled road users alone. Returns per clip and calibration the median error within 40 m, the camera height's
    and focal length's log errors, and a summary."""
    import tempfile

    from topview.camera.select import calibrate_clip
    from topview.camera.view import clip_background
    from topview.geometry.observations import build_observations
    from topview.vp.tracks import pool_tracks

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        renders, _ = render_scenes(Path(tmp), seeds, clips * frames)
        for k, render in enumerate(renders):
            truth = json.loads(render.truth_json.read_text())
            c = truth["camera"]
            objects = pd.read_parquet(render.objects)
            tracks = detector_like_tracks(objects, c, k)
            background = clip_background(render.video)
            part = (objects["frame"] // frames).to_numpy()
            own = [tracks[part == i].assign(frame=lambda t, i=i: t["frame"] - i * frames,
                                            t_s=lambda t, i=i: t["t_s"] - i * frames / truth["fps"])
                   for i in range(clips)]
            together, together_vp = calibrate_clip(background, pool_tracks(own), mode="metric")
            for i in range(clips):
                alone, alone_vp = calibrate_clip(background, own[i], mode="metric")
                seen = objects[part == i]
                for how, cal, geometry in (("alone", alone, alone_vp),
                                           (f"{clips} clips pooled", together, together_vp)):
                    obs = build_observations(own[i], cal, truth["fps"], float(geometry.vp[0])).set_index(
                        ["frame", "track_id"]).loc[list(zip(seen["frame"] - i * frames, seen["object_id"]))]
                    err = np.hypot(*(obs[["x_m", "y_m"]].to_numpy() - seen[["bev_x_m", "bev_y_m"]].to_numpy()).T)
                    rows.append({"seed": 500 + k, "clip": i, "calibration": how,
                                 "median_error_within_40m": np.median(err[seen["distance_m"].to_numpy() < 40]),
                                 "height_m": cal.camera.height_m,
                                 "height_log_error": abs(np.log(cal.camera.height_m / c["height_m"])),
                                 "focal_log_error": abs(np.log(cal.camera.focal_px / c["focal_px"]))})
    df = pd.DataFrame(rows)
    summary = df.groupby("calibration").agg(
        median_error_within_40m=("median_error_within_40m", "median"),
        mean_error_within_40m=("median_error_within_40m", "mean"),
        height_log_error=("height_log_error", "median"), focal_log_error=("focal_log_error", "median"))
    summary["height_spread_over_clips"] = df.groupby(["calibration", "seed"])["height_m"].agg(
        lambda h: h.max() / h.min()).groupby("calibration").median()
    return df, summary


def stationary_table(df: pd.DataFrame) -> pd.DataFrame:
    """The ``stationary`` flag against the renderer's speed under :data:`STATIONARY_MPS` (parked, queuing and
    standing road users), per mode (not the paper's, whose BEV has no metres), within 40 m and at every range:
    precision, recall and F1 of "stationary"."""
    from topview.evaluation.stationary import flag_agreement
    from topview.geometry.observations import STATIONARY_MPS

    rows = {}
    for mode, g in df[~df["mode"].str.startswith("paper")].groupby("mode"):
        for where, pick in (("within 40 m", g["distance_m"] < 40), ("all", slice(None))):
            a = flag_agreement(g["true_speed_mps"][pick] < STATIONARY_MPS, g["stationary"][pick])
            rows.setdefault(mode, {}).update({(where, k): a[k] for k in ("truth_share", "precision", "recall", "f1")})
    out = pd.DataFrame(rows).T
    out.columns = pd.MultiIndex.from_tuples(out.columns)
    return out


def speed_table(df: pd.DataFrame) -> pd.DataFrame:
    """Ground-speed error (m/s) of the moving road users (true speed over 0.5 m/s) by distance from the camera,
    per mode: median and 95th percentile of |ours - true| where ours is known, the share known, and the fastest
    speed we gave."""
    moving = df[(df["true_speed_mps"] > 0.5) & ~df["mode"].str.startswith("paper")].copy()
    moving["speed_err"] = (moving["speed_mps"] - moving["true_speed_mps"]).abs()
    return moving.groupby(["mode", "range"], observed=True).agg(
        median=("speed_err", "median"), p95=("speed_err", lambda e: np.nanpercentile(e, 95) if e.notna().any()
                                            else np.nan),
        known=("speed_mps", lambda v: v.notna().mean()), fastest=("speed_mps", "max")).unstack("range")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", nargs="+", default=["synth", "brno", "eth"], choices=["synth", "brno", "eth", "pool"],
                    help="pool (not run by default, about 8 min): each synthetic scene's three clips calibrated "
                         "alone and pooled")
    ap.add_argument("--seeds", type=int, default=12)
    ap.add_argument("--brno-perturb", choices=sorted(PERTURBATIONS), default=None,
                    help="brno: shift each still by half a pixel or blur it by 0.5 px first (how stable the "
                         "calibration is under a change that moves nothing)")
    ap.add_argument("--lens-k", type=float, default=0.0, metavar="K",
                    help="synth: see the scenes through a division-model lens K (< 0 barrel, e.g. -0.5) and report "
                         "the pinhole calibration beside the lens-corrected one")
    ap.add_argument("--brno-width", type=int, default=None, metavar="W",
                    help="brno: resample each 1920x1080 still to W px wide first (352: JamCam's width)")
    ap.add_argument("--still-input-size", type=int, default=None, metavar="N",
                    help="run the detector on the stills (Brno, ETH) at an NxN input (the manifest's "
                         "detector.input_size; default: the model's own 416)")
    args = ap.parse_args()
    pd.set_option("display.width", 200)
    pd.set_option("display.float_format", "{:.3f}".format)
    if "synth" in args.only:
        print("\n== Synthetic scenes: BEV position error (m) by distance from the camera, per mode ==")
        table, summary, speeds, still = synthetic(args.seeds, lens_k=args.lens_k)
        print(table.to_string())
        print(summary.to_string())
        print("  ground speed error (m/s) of the moving road users, by distance from the camera:")
        print("  " + speeds.to_string().replace("\n", "\n  "))
        print("  the stationary flag against the renderer's speed under 0.5 m/s (parked, queuing, standing):")
        print("  " + still.to_string().replace("\n", "\n  "))
    if "pool" in args.only:
        print("\n== Synthetic scenes, three 10 s clips of each camera: each clip calibrated alone vs the three "
              "pooled ==")
        per_clip, summary = pooled(args.seeds)
        print(per_clip.to_string())
        print(summary.to_string())
    if "brno" in args.only:
        at = f", the stills resampled to {args.brno_width} px wide" if args.brno_width else ""
        print(f"\n== BrnoCompSpeed sessions 0-3{at}: relative error of the distanceMeasurement pairs ==")
        print(brno(args.still_input_size, args.brno_perturb, args.brno_width).to_string())
    if "eth" in args.only:
        print("\n== ETH/BIWI: ground positions from our calibration of reference.png vs the H.txt / obsmat truth ==")
        print(eth(still_input_size=args.still_input_size).to_string())


if __name__ == "__main__":
    main()
