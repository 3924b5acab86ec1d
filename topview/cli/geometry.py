"""`topview vp`, `camera` and `calibrate`: the scene geometry and the camera of a still or a clip."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from topview.cli.inputs import (frame_and_pooled_tracks, frame_and_tracks, left_out_warnings,
                                load_manifest_or_default)

log = logging.getLogger("topview")


def cmd_vp(args: argparse.Namespace) -> int:
    import json

    from topview.io.images import ImageError
    from topview.io.manifest import ManifestError
    from topview.io.models import ModelNotFoundError
    from topview.io.video import STILL_SUFFIXES, ClipError
    from topview.vp import estimate

    if args.method in ("tracks", "motion") and Path(args.input).suffix.lower() in STILL_SUFFIXES:
        print(f"error: --method {args.method} needs a clip (vehicles moving), not a still", file=sys.stderr)
        return 2
    try:
        with_tracks = args.method in ("tracks", "motion", "auto")
        manifest = load_manifest_or_default(args.manifest) if with_tracks else None
        # asked for by name, the motion is traced whatever the manifest says; for auto, as the pipeline does
        with_motion = args.method == "motion" or (args.method == "auto" and manifest.geometry.motion_vp)
        image, tracks, motion, left_out = frame_and_pooled_tracks(args, manifest, with_tracks=with_tracks,
                                                                   with_motion=with_motion)
        for warning in left_out_warnings(left_out):
            log.warning(warning)
        geometry = estimate(image, args.method, tracks=tracks, motion=motion, looks_down=not args.photo)
    except (ImageError, ClipError, ManifestError, ModelNotFoundError, FileNotFoundError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(geometry.as_json()))
    else:
        vp, hz = geometry.vp, geometry.horizon
        print(f"vp: ({vp[0]:.1f}, {vp[1]:.1f}) px  horizon: {hz[0]:.4f}*x + {hz[1]:.4f}*y + {hz[2]:.1f} = 0  "
              f"method: {geometry.method}  confidence: {geometry.confidence:.2f}")
    return 0


def _lane_dashes(values: list[str] | None) -> list[tuple[float, float]] | None:
    """``--lane-dashes 3,6 6,12`` as [(3, 6), (6, 12)], checked as the manifest's ``geometry.lane_dashes_m`` is."""
    if values is None:
        return None
    from pydantic import ValidationError

    from topview.io.manifest import Geometry

    unreadable = ValueError(f"{' '.join(values)}: give each pattern as LINE,GAP in metres, e.g. 3,6")
    try:
        pairs = [tuple(float(v) for v in value.split(",")) for value in values]
    except ValueError:
        raise unreadable from None
    if any(len(p) != 2 for p in pairs):
        raise unreadable
    try:
        return Geometry(lane_dashes_m=pairs).lane_dashes_m
    except ValidationError as err:
        raise ValueError("; ".join(e["msg"].removeprefix("Value error, ") for e in err.errors())) from None


def _with_road_standards(geometry, code: str):
    """The manifest's ``geometry`` with a country's road-marking standards instead of its own dashes and lane
    width (``--road-standards``; ``--lane-dashes`` and ``--lane-width`` still win)."""
    from topview.io.manifest import Geometry

    return Geometry.model_validate({**geometry.model_dump(exclude={"lane_dashes_m", "lane_width_m",
                                                                   "road_standards"}), "road_standards": code})


def cmd_camera(args: argparse.Namespace) -> int:
    import json

    import numpy as np

    from topview.camera.calibrate import scale_warnings
    from topview.camera.select import calibrate_clip
    from topview.camera.focal_fit import focal_fit_warning
    from topview.camera.stability import focal_copies
    from topview.io.images import ImageError
    from topview.io.manifest import LANE_WIDTH_RANGE_M, CalibrationOverride, ManifestError
    from topview.io.models import ModelNotFoundError
    from topview.io.video import ClipError

    lo, hi = LANE_WIDTH_RANGE_M
    if args.lane_width is not None and not lo <= args.lane_width <= hi:
        print(f"error: --lane-width {args.lane_width:g}: a lane is {lo:g}-{hi:g} m wide (metres, not feet)",
              file=sys.stderr)
        return 2
    try:
        dashes = _lane_dashes(args.lane_dashes)
    except ValueError as err:
        print(f"error: --lane-dashes: {err}", file=sys.stderr)
        return 2
    try:
        manifest = load_manifest_or_default(args.manifest)
        if args.road_standards is not None:  # this road's country: its sizes over the manifest's
            manifest = manifest.model_copy(update={"geometry": _with_road_standards(manifest.geometry,
                                                                                    args.road_standards)})
        if dashes is not None:
            manifest = manifest.model_copy(update={"geometry": manifest.geometry.model_copy(
                update={"lane_dashes_m": dashes})})
        camera = manifest.camera_table().get(args.camera or manifest.clip_camera_id(args.input) or "")
        frame, tracks, motion, left_out = frame_and_pooled_tracks(args, manifest, with_tracks=True,
                                                                   detect_still=True,
                                                                   with_motion=manifest.geometry.motion_vp)
        override = camera.calibration if camera else None
        afresh = (args.pool or args.save or args.lane_width is not None or dashes is not None
                  or args.road_standards is not None)
        if afresh and override is not None:  # estimate afresh, not from a camera saved earlier
            override = override.without_saved_camera()
        if args.lane_width is not None:  # in range: checked above
            override = (override or CalibrationOverride()).model_copy(update={"lane_width_m": args.lane_width})
        calibration, geometry = calibrate_clip(frame, tracks, override, args.mode,
                                               class_sizes=manifest.geometry.class_sizes_m, motion=motion,
                                               dash_patterns=manifest.geometry.lane_dashes_m,
                                               lane_width_m=manifest.geometry.lane_width_m)
    except (ImageError, ClipError, ManifestError, ModelNotFoundError, ValueError, FileNotFoundError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    out = {**calibration.as_json(), "vp": geometry.vp.tolist(), "horizon": geometry.horizon.tolist(),
           "vp_method": geometry.method, "vp_confidence": geometry.confidence}
    if out["mode"] != "paper":  # (the paper's BEV is in bottom-line pixels: its scale is its z / x)
        from topview.camera.visible import scale_m_per_px

        out["scale_m_per_px"] = scale_m_per_px(calibration, frame.shape[1], frame.shape[0])
    if args.pool:
        out["pooled"] = {"inputs": 1 + len(args.pool) - len(left_out), "left_out": left_out}
    # logged, and kept in the JSON for whoever reads it rather than the terminal
    warnings = left_out_warnings(left_out)
    stability = out.get("stability")
    if stability is not None and not stability["stable"] and out.get("focal_fit"):
        warnings.append(f"the vertical VP's focal length moves {stability['focal_ratio']:.2f}x when this view is "
                        f"resampled by half a pixel ({focal_copies(stability)}): the broken lines against the other "
                        f"sizes set it instead, {calibration.camera.focal_px:.0f} px (focal_fit)")
    elif stability is not None and not stability["stable"]:
        warnings.append(f"the focal length moves {stability['focal_ratio']:.2f}x when this view is resampled by half "
                        f"a pixel ({focal_copies(stability)}): its distances are uncertain"
                        + ("; --save keeps it all the same" if args.save else ""))
    if out.get("focal_fit_ambiguous"):  # (metric cameras only)
        warnings.append(focal_fit_warning(out, calibration.camera.focal_px))
    if out["mode"] == "metric":
        from topview.vp.auto import evidence_disagreement

        warnings += scale_warnings(calibration.evidence)
        doubt = evidence_disagreement(geometry, frame.shape[1], frame.shape[0])
        if doubt:
            warnings.append(doubt)
    for warning in warnings:
        log.warning(warning)
    out["warnings"] = warnings
    if args.to_ground:
        try:
            pts = np.array([[float(v) for v in p.split(",")] for p in args.to_ground])
        except ValueError:
            print(f"error: --to-ground takes X,Y pixel pairs, got {args.to_ground}", file=sys.stderr)
            return 2
        ground = calibration.to_ground(pts)
        pose = calibration.evidence.get("map_pose")
        if pose is not None:  # a survey in a map CRS: its ground on the national grid
            if getattr(calibration, "ground_frame", None) is None:  # (a bare homography's frame is about its centre)
                from topview.geo.transform import bev_to_bng

                ground = np.column_stack(bev_to_bng(ground[:, 0], ground[:, 1], *pose))
            out["ground_crs"] = "EPSG:27700"
        out["ground"] = [[None if not np.isfinite(v) else float(v) for v in g] for g in ground]
    if args.save:
        error = _save_pooled_camera(args, camera, calibration, frame, out)
        if error:
            print(f"error: {error}", file=sys.stderr)
            return 1
    print(json.dumps(out, default=float) if args.json else json.dumps(out, indent=2, default=float))
    return 0


def _save_pooled_camera(args, camera, calibration, frame, out: dict) -> str | None:
    """Write the estimated metric camera into the camera's manifest entry (and the view it belongs to, the
    signature of the ``frame`` calibrated on, beside the manifest, so that clips of another view are not forced
    into it); an error message, or None."""
    import numpy as np

    from topview.camera.view import background_signature
    from topview.io.manifest import ManifestError
    from topview.io.manifest_edit import save_camera_overrides
    from topview.io.video import STILL_SUFFIXES

    cam_id = args.camera or (camera.id if camera else None)
    if getattr(calibration, "mode", None) != "metric":
        return "--save keeps a metric camera; this calibration is " + str(getattr(calibration, "mode", "?"))
    if not cam_id:
        return "--save needs --camera ID (no camera id in the file name)"
    if not args.manifest.is_file():
        return f"--save: manifest {args.manifest} not found"
    c = calibration.camera
    values = {"mode": "metric", "focal_px": c.focal_px, "camera_height_m": c.height_m, "tilt_deg": c.tilt_deg,
              "roll_deg": c.roll_deg, "road_yaw_deg": calibration.evidence.get("road_yaw_deg") or 0.0,
              "image_size": [int(frame.shape[1]), int(frame.shape[0])],
              "confidence": float(calibration.confidence),
              "scale_rel_error": calibration.evidence.get("scale_rel_error"),
              "focal_rel_error": calibration.evidence.get("focal_rel_error"),
              "lens_k": None if calibration.lens is None else float(calibration.lens.k)}
    stills = Path(args.input).suffix.lower() in STILL_SUFFIXES  # (None drops an earlier save's other count)
    pooled = out.get("pooled", {}).get("inputs", 1)
    values.update({"pooled_clips": None if stills else pooled, "pooled_stills": pooled if stills else None})
    defaults = _entry_defaults(camera)
    rel = Path("calibration_views") / f"{cam_id}.npy"
    (args.manifest.parent / rel.parent).mkdir(exist_ok=True)
    np.save(args.manifest.parent / rel, background_signature(frame).astype(np.float16))
    values["view_signature"] = rel.as_posix()
    try:
        save_camera_overrides(args.manifest, cam_id, values, defaults=defaults)
    except ManifestError as err:
        return f"--save: {err}"
    out["saved_to"] = f"{args.manifest} cameras[id={cam_id}].calibration"
    return None


def cmd_calibrate(args: argparse.Namespace) -> int:
    import json

    from topview.camera.preview import draw_preview
    from topview.camera.select import calibrate_clip
    from topview.io.manifest import CalibrationOverride, ManifestError, load_manifest
    from topview.io.manifest_edit import save_camera_overrides
    from topview.io.models import ModelNotFoundError
    from topview.io.video import ClipError

    try:
        manifest = load_manifest(args.manifest)
        camera = manifest.camera_table().get(args.camera)
        clip = args.clip or next((str(c) for c in manifest.clip_paths()
                                  if manifest.clip_camera_id(c) == args.camera), None)
        if clip is None:
            raise ValueError(f"no clip of camera {args.camera} in the manifest's archive; give one with --clip")
        frame, tracks, motion = frame_and_tracks(str(clip), manifest, args.max_frames, with_tracks=True,
                                                  with_motion=manifest.geometry.motion_vp)
        old = camera.calibration if camera is not None and camera.calibration else CalibrationOverride()
        manual = args.z is not None or args.x is not None
        override = old.model_copy(update={"mode": "paper", "z": args.z if args.z is not None else (old.z or 1.0),
                                          "x": args.x if args.x is not None else (old.x or 0.0)}) if manual else old
        calibration, geometry = calibrate_clip(frame, tracks, override, "paper" if manual else None,
                                               class_sizes=manifest.geometry.class_sizes_m, motion=motion,
                                               dash_patterns=manifest.geometry.lane_dashes_m,
                                               lane_width_m=manifest.geometry.lane_width_m)
    except (ManifestError, ClipError, ModelNotFoundError, ValueError, FileNotFoundError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    # a survey in a map CRS places the camera itself (position and view heading), as the pipeline takes it
    pose = getattr(calibration, "evidence", {}).get("map_pose")
    lonlat = tuple(pose[:2]) if pose else (camera.lonlat if camera else None)
    heading = args.heading if args.heading is not None else (
        pose[2] if pose else (camera.heading_deg if camera is not None else None))
    road_yaw = getattr(calibration, "evidence", {}).get("road_yaw_deg")
    if heading is None and old.road_bearing_deg is not None and old.road_bearing_of == "view" and road_yaw is not None:
        from topview.geo.heading import view_heading_from_road  # as the night heads the clip

        heading = view_heading_from_road(old.road_bearing_deg, road_yaw)
    units = "m" if getattr(calibration, "mode", "") != "paper" else "BEV units"
    title = (f"{args.camera}  mode {calibration.mode}"
             + (f", z {override.z:g}, x {override.x:g}" if manual else "") + f"  ({Path(clip).name})")
    if args.preview:
        draw_preview(frame, calibration, tracks, title, heading, units, out=args.preview, camera_lonlat=lonlat)
    out = {"camera": args.camera, "clip": str(clip), "mode": calibration.mode, "vp": geometry.vp.tolist(),
           "z": override.z if manual else None, "x": override.x if manual else None, "heading_deg": heading,
           "preview": str(args.preview) if args.preview else None, "saved": False}
    if args.save:
        values = {"mode": "paper", "z": float(override.z), "x": float(override.x)} if manual else None
        try:
            save_camera_overrides(args.manifest, args.camera, values, args.heading, _entry_defaults(camera))
        except ManifestError as err:
            print(f"error: not saved, the edit would break the manifest: {err}", file=sys.stderr)
            return 2
        out["saved"] = True
    print(json.dumps(out, indent=2, default=float))
    return 0


def _entry_defaults(camera) -> dict:
    """What a new manifest entry for ``camera`` starts with: TfL's name and position where known."""
    if camera is None:
        return {}
    return {k: v for k, v in {"name": camera.name, "lat": camera.lat, "lon": camera.lon}.items() if v not in (None, "")}
