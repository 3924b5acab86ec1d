"""Choose and build the camera model of a clip: explicit (surveyed), paper (manual z / x) or metric (automatic)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from topview.camera.calibrate import (Calibration, _angles, calibrate_metric, distance_rel_errors, pick_vp2,
                                      state_distance_errors, unit_camera)
from topview.camera.dashes import DashPatterns
from topview.camera.focal_fit import calibrator, find_dashed_lines, refine_focal
from topview.camera.homography import explicit_homography, paper_homography
from topview.camera.lanes import lane_marking_offsets
from topview.camera.lens import DivisionLens, dark_surround_mask, estimate_lens
from topview.camera.pinhole import PinholeCamera
from topview.camera.stability import focal_stability
from topview.camera.survey import (MAX_REPROJECTION_SHARE, fit_survey, odd_point_out, reprojection_px,
                                   survey_points_of_homography)
from topview.frame_edge import EDGE_PX, whole_boxes
from topview.vp import estimate
from topview.vp.lines import detect_segments
from topview.vp.types import SceneGeometry


def saved_camera(override, width: int, height: int):
    """The metric camera saved in the manifest (e.g. pooled over several clips), at this frame's size."""
    w0, h0 = override.image_size
    if abs(width / height - w0 / h0) > 0.01:
        raise ValueError(f"the saved camera was estimated on {w0}x{h0} frames, this clip is {width}x{height} "
                         f"(another aspect ratio: the view has changed; re-run `topview camera ... --save`)")
    k = width / w0
    lens = DivisionLens(float(override.lens_k), width, height) if override.lens_k else None
    # a camera saved through a lens lives on that lens' canvas (of the frame size it was saved at, scaled)
    size = lens.canvas_size if lens is not None else (width, height)
    cam = PinholeCamera(*size, override.focal_px * k, override.camera_height_m, override.tilt_deg, 0.0,
                        override.roll_deg)
    yaw = np.radians(override.road_yaw_deg or 0.0)
    vp = cam.vanishing_point([np.sin(yaw), np.cos(yaw), 0.0])
    source = f"saved in the manifest ({override.pooled_over()})" if override.pooled_over() else "saved in the manifest"
    confidence = override.confidence if override.confidence is not None else 1.0  # 1.0: set by hand
    # the stated errors as estimated (none for a camera set by hand); the distances' as if lateral sizes set the scale
    errors = {"scale_rel_error": override.scale_rel_error, "focal_rel_error": override.focal_rel_error,
              **distance_rel_errors(override.scale_rel_error, override.focal_rel_error)}
    cal = Calibration(cam, "metric", confidence, {"road_yaw_deg": override.road_yaw_deg or 0.0, "focal_source": source,
                                            "scale_source": source, "vp": vp.tolist(),
                                            "horizon": cam.horizon().tolist(), **errors}, lens)
    return cal, SceneGeometry(vp, cam.horizon(), "saved camera", confidence, {})


def survey_pairs(override, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """The manifest survey's image <-> ground point pairs (a homography's own, sampled: see
    :func:`~topview.camera.survey.survey_points_of_homography`); the ground in the national grid (EPSG:27700)
    when the survey gives its ``ground_crs``."""
    from topview.geo.transform import crs_to_bng

    if override.image_points:
        image_points, ground = np.asarray(override.image_points, float), np.asarray(override.ground_points, float)
    else:
        image_points, ground = survey_points_of_homography(override.homography, width, height)
    if override.ground_crs:
        ground = np.column_stack(crs_to_bng(ground[:, 0], ground[:, 1], override.ground_crs))
    return image_points, ground


def surveyed_camera(override, width: int, height: int, geometry: SceneGeometry):
    """Explicit mode: the pinhole camera of the manifest's surveyed points (or of its homography, sampled), so
    that road users get 3D boxes and ground-contact points as in metric mode, in its BEV, and their place in the
    survey's frame (``to_ground``); the bare homography (box bottom centres) where no camera above the ground fits
    the survey. A survey in a map CRS (``ground_crs``) places the camera itself: ``evidence["map_pose"]``."""
    from topview.geo.transform import map_pose

    image_points, ground_points = survey_pairs(override, width, height)
    outside = ~((image_points >= -1.0) & (image_points <= [width + 1.0, height + 1.0])).all(axis=1)
    if outside.any():  # clicked on another frame size (a full-resolution still, a resized copy)
        raise ValueError(f"{int(outside.sum())} of the survey's {len(image_points)} image_points lie outside this "
                         f"{width}x{height} frame (e.g. {np.round(image_points[outside][0], 1).tolist()}): they "
                         "must be pixels of this camera's clips, as clicked on one of their frames")
    on_map = override.ground_crs is not None
    fit = fit_survey(image_points, ground_points, width, height, right_handed=on_map)
    if fit is None:
        if on_map:  # no camera: the frame is the grid's, about the survey's centre (metres stay small)
            centre = ground_points.mean(axis=0)
            flat = explicit_homography(width, height, None, image_points, ground_points - centre)
            flat.evidence["map_pose"] = map_pose(*centre, 0.0)
        else:
            flat = explicit_homography(width, height, override.homography, override.image_points,
                                       override.ground_points)
        odd = odd_point_out(image_points, ground_points, width, height, right_handed=on_map)
        flat.evidence["camera_fit"] = (
            f"no pinhole camera above the ground reprojects the survey within {MAX_REPROJECTION_SHARE:.0%} of the "
            f"image diagonal: box bottom centres are taken as ground points"
            + ("" if odd is None else f"; without point {odd[0]} (pixel {np.round(image_points[odd[0]], 1).tolist()}) "
               f"the others fit one, which puts that pixel {odd[1]:.1f} m from its surveyed ground point: check it "
               "(a typo, or a point off the road's plane)"))
        return flat
    cam = fit.camera
    road_yaw = override.road_yaw_deg if override.road_yaw_deg is not None else \
        _angles(geometry.vp, cam.horizon(), cam.focal_px, width, height)[2]
    confidence = override.confidence if override.confidence is not None else 1.0
    source = "homography from the manifest" if not override.image_points else \
        f"{len(image_points)} surveyed point pairs"
    miss = reprojection_px(fit.camera, fit.frame, image_points, ground_points)
    survey = {"source": source, "points": len(image_points), "reprojection_rms_px": fit.rms_px,
              "reprojection_px": np.round(miss, 2).tolist(),  # per point: the one to check first is the largest
              **({"crs": override.ground_crs, "frame": "EPSG:27700"} if on_map else {})}
    evidence = {"road_yaw_deg": road_yaw, "focal_source": f"survey ({source})", "scale_source": f"survey ({source})",
                "vp": cam.vanishing_point([np.sin(np.radians(road_yaw)), np.cos(np.radians(road_yaw)), 0.0]).tolist(),
                "horizon": cam.horizon().tolist(), "survey": survey}
    if on_map:
        evidence["map_pose"] = map_pose(*fit.frame.offset, fit.frame.view_bearing_deg())
    return Calibration(cam, "explicit", confidence, evidence, None, fit.frame)


def camera_mode(override=None, mode: str | None = None) -> str:
    """The mode a clip is calibrated in: ``mode`` when forced, else the manifest's ``calibration.mode``, else
    explicit where a survey (homography or point pairs) is given, else metric."""
    mode = mode or (override.mode if override is not None and override.mode else None)
    if mode is None and override is not None and (override.homography or override.image_points):
        mode = "explicit"
    return mode or "metric"


def calibrate_clip(frame_bgr: np.ndarray, tracks: pd.DataFrame | None, override=None, mode: str | None = None,
                   vp_method: str = "auto", class_sizes: dict | None = None, lens: str = "auto",
                   motion: pd.DataFrame | None = None, dash_patterns: DashPatterns | None = None,
                   lane_width_m: float | None = None):
    """The clip's camera and the scene geometry it came from.

    ``override`` is the manifest camera's ``calibration`` section (or None); ``mode`` forces a mode;
    ``class_sizes``: the manifest's ``geometry.class_sizes_m`` (the local fleet's sizes); ``lens``: "auto"
    estimates the lens distortion of a metric camera (and corrects it when it is clear), "off" takes a pinhole;
    ``motion``: the clip's feature tracks (:meth:`topview.vp.motion.FeatureTracer.points`), for the road VP;
    ``dash_patterns``: the manifest's ``geometry.lane_dashes_m`` (the road's broken-line standards);
    ``lane_width_m``: the manifest's ``geometry.lane_width_m``, where the camera's ``calibration`` sets none.
    ``tracks`` None: no road users (a still whose detector is missing), the lane markings alone scale it.
    """
    if tracks is None:
        tracks = pd.DataFrame(columns=["frame", "track_id", "class", "x1", "y1", "x2", "y2"])
    h, w = frame_bgr.shape[:2]
    mode = camera_mode(override, mode)
    if mode == "metric" and override is not None and override.has_metric_camera:
        return saved_camera(override, w, h)
    if mode == "metric" and lens != "off":
        return _metric_through_lens(frame_bgr, tracks, override, vp_method, class_sizes, motion, dash_patterns,
                                    lane_width_m)
    geometry = estimate(frame_bgr, vp_method, tracks=tracks, motion=motion)
    if mode == "metric":
        return _metric(frame_bgr, tracks, geometry, override, class_sizes, dash_patterns=dash_patterns,
                       lane_width_m=lane_width_m)
    if mode == "explicit":
        if override is None or not (override.homography or override.image_points):
            raise ValueError("explicit mode needs calibration.homography or image_points/ground_points in the "
                             "manifest")
        return surveyed_camera(override, w, h, geometry), geometry
    if mode == "paper":
        z = override.z if override is not None and override.z else 1.0
        x = override.x if override is not None and override.x is not None else 0.0
        return paper_homography(geometry.vp, w, h, z=z, x=x), geometry
    raise ValueError(f"unknown camera mode {mode!r}; choose metric, paper or explicit")


def _metric_through_lens(frame_bgr: np.ndarray, tracks: pd.DataFrame, override, vp_method: str,
                         class_sizes: dict | None, motion: pd.DataFrame | None = None,
                         dash_patterns: DashPatterns | None = None, lane_width_m: float | None = None):
    """The metric camera, on the undistorted canvas when the frame shows lens distortion
    (:func:`~topview.camera.lens.estimate_lens`, or the camera's ``calibration.lens_k`` in the manifest: 0 is a
    pinhole); the returned geometry (VP, horizon) is in canvas pixels then."""
    h, w = frame_bgr.shape[:2]
    fixed = override.lens_k if override is not None else None
    if fixed is not None:
        lens = DivisionLens(float(fixed), w, h) if fixed else None
        found = {"k": float(fixed), "applied": bool(fixed), "reason": "set in the manifest (calibration.lens_k)"}
    else:
        estimated = estimate_lens(frame_bgr)
        lens, found = estimated.lens(w, h), estimated.as_json()
    mask = None
    if lens is not None:
        tracks = tracks_on_canvas(tracks, lens)
        motion = points_on_canvas(motion, lens)
        mask = dark_surround_mask(frame_bgr)
    geometry = estimate(frame_bgr, vp_method, tracks=tracks, lens=lens, mask=mask, motion=motion)
    cal, geometry = _metric(frame_bgr, tracks, geometry, override, class_sizes, lens, mask, dash_patterns,
                            lane_width_m)
    cal.lens = lens
    cal.evidence["lens_estimate"] = found
    return cal, geometry


def tracks_on_canvas(tracks: pd.DataFrame, lens, border_px: float = EDGE_PX) -> pd.DataFrame:
    """Tracks with their boxes moved onto a lens' undistorted canvas (the boxes bounding the bent edges). Boxes
    cut by the frame's edge are left out first: on the canvas the frame's edge is no longer the image's, so the
    size fits could not tell them from whole ones; so are boxes the lens model cannot map (a fisheye's rim)."""
    if tracks is None or tracks.empty:
        return tracks
    out = whole_boxes(tracks, lens.width, lens.height, border_px).copy()
    c = lens.boxes_to_canvas(out[["x1", "y1", "x2", "y2"]].to_numpy(float))
    out[["x1", "y1", "x2", "y2"]] = c
    return out[np.isfinite(c).all(1)]


def points_on_canvas(points: pd.DataFrame | None, lens) -> pd.DataFrame | None:
    """Feature tracks (id, frame, x, y) moved onto a lens' undistorted canvas, where a straight drive is a straight
    track again; points the lens model cannot map are left out."""
    if points is None or points.empty:
        return points
    xy = lens.to_canvas(points[["x", "y"]].to_numpy(float))
    ok = np.isfinite(xy).all(1)
    return points[ok].assign(x=xy[ok, 0], y=xy[ok, 1])


def _metric(frame_bgr: np.ndarray, tracks: pd.DataFrame, geometry: SceneGeometry, override,
            class_sizes: dict | None, lens=None, mask: np.ndarray | None = None,
            dash_patterns: DashPatterns | None = None, lane_width_m: float | None = None):
    """The metric camera from the scene geometry; with a ``lens``, on its undistorted canvas (``mask``: the
    frame's pixels whose line segments count); ``lane_width_m``: the manifest's, where the camera sets none."""
    if override is not None and override.lane_width_m:
        lane_width_m = override.lane_width_m
    h, w = frame_bgr.shape[:2] if lens is None else lens.canvas_size[::-1]
    lines = geometry.extra.get("lines_result") or (geometry if geometry.method == "lines"
                                                   else estimate(frame_bgr, "lines", lens=lens, mask=mask))
    vp2 = pick_vp2(lines, w, h)
    zenith = lines.extra.get("zenith")
    cam1, ev = unit_camera(geometry.vp, geometry.horizon, w, h, vp2=vp2, zenith=zenith)
    segments = detect_segments(frame_bgr, mask, lens=lens)  # the lane markings', under any camera
    offsets = lane_marking_offsets(frame_bgr, cam1, geometry.vp, ev["road_yaw_deg"], mask=mask, lens=lens,
                                   segments=segments)
    dashed = find_dashed_lines(frame_bgr, cam1, ev["road_yaw_deg"], geometry.vp, geometry.horizon, dash_patterns,
                               mask=mask, lens=lens) if dash_patterns else None
    # lane widths set the scale of a still (no trajectories; its detected road users add theirs); on clips the
    # tracked road users do, seen at many depths. Broken lines of a given standard count on both (their period is
    # a painted length, whatever the traffic)
    still = len(tracks) == 0 or tracks["frame"].nunique() == 1
    cal = calibrate_metric(geometry.vp, geometry.horizon, w, h, tracks=tracks, vp2=vp2, zenith=zenith,
                           lane_offsets_unit=offsets if still else None,
                           lane_width_m=lane_width_m, class_sizes=class_sizes, dashed_lines=dashed,
                           dash_patterns=dash_patterns)
    stability = focal_stability(frame_bgr, geometry.vp, cal.camera.focal_px, cal.camera.tilt_deg,
                                cal.evidence["focal_source"], lens=lens, mask=mask)
    cal.evidence["stability"] = stability.as_json()
    cal.evidence["zenith_refused"] = lines.extra.get("zenith_refused")  # a rolled "zenith" not taken (vp.lines)
    state_distance_errors(cal, stability.ratio)  # the focal length's spread over the copies widens its error
    if dashed:
        cal = refine_focal(cal, calibrator(frame_bgr, geometry.vp, geometry.horizon, w, h, dashed, dash_patterns,
                                           tracks, lane_segments=segments if still else None, mask=mask, lens=lens,
                                           lane_width_m=lane_width_m, class_sizes=class_sizes))
    cal.confidence *= stability.confidence_factor
    cal.confidence = float(cal.confidence * max(geometry.confidence, 0.2))
    cal.evidence["vp_method"] = geometry.method
    cal.evidence["vp_confidence"] = geometry.confidence
    return cal, geometry
