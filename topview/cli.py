"""``topview`` command line. Each sub-command is a thin shell over a library function."""

from __future__ import annotations

import argparse
import logging
import sys
from functools import lru_cache
from pathlib import Path

from topview import __version__

log = logging.getLogger("topview")

EPILOG = """examples:
  topview run clip.mp4 --out out/                       # YOLOX-Nano + ByteTrack, writes out/<camera>/<clip>/
  topview run clip.mp4 --tracker deepsort --max-frames 100
  topview run clip.mp4 --detector replay:gt.txt         # replay boxes from a MOT file instead of detecting
  topview synth --out synth/ --seed 3 --weather night   # a synthetic clip with exact ground truth
  rerun out/<camera>/<clip>/recording.rrd               # inspect the result in the Rerun viewer
  topview analytics positions.parquet --camera 00001.03601 --out gis/   # occupancy, 2 m contacts, GeoPackage
  topview report --manifest data_manifest.yaml --date 2019-06-28 --out report/

Model files are found by name: --detector path, then $TOPVIEW_MODELS, then ~/.cache/topview/models.
"""


def _cmd_run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from topview.io.manifest import ManifestError
    from topview.io.models import ModelNotFoundError
    from topview.io.video import ClipError, ClipReader
    from topview.pipeline import run_clip

    try:
        manifest = _load_manifest_or_default(args.manifest)
    except ManifestError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    # the same root the day report reads by default
    out_root = args.out if args.out is not None else manifest.resolve(manifest.outputs.root)
    status = 0
    for clip in args.clips:
        try:
            with ClipReader(clip) as reader:
                total = reader.info.frame_count if args.max_frames is None else min(args.max_frames,
                                                                                    reader.info.frame_count)
            with tqdm(total=total, desc=Path(clip).name[-30:], unit="frame", disable=args.quiet) as bar:
                result = run_clip(clip, manifest, out_root=out_root, detector=args.detector, tracker=args.tracker,
                                  max_frames=args.max_frames, write_rerun=not args.no_rerun,
                                  log_frames=False if args.no_frames else None, on_frames=bar.update,
                                  blur_people=args.blur_people)
        except (ClipError, ModelNotFoundError, ValueError, FileNotFoundError) as err:
            print(f"error: {err}", file=sys.stderr)
            status = 1
            continue
        n_tracks = result.tracks["track_id"].nunique()
        t = result.times
        print(f"{clip}: {t.frames} frames, {n_tracks} tracks, {len(result.tracks)} observations -> {result.out_dir}"
              f"  [decode {t.decode_s:.1f}s, detect {t.detect_s:.1f}s, track {t.track_s:.1f}s, write {t.write_s:.1f}s]")
    return status


def _cmd_synth(args: argparse.Namespace) -> int:
    from topview.synth import synth

    try:
        width, height = (int(v) for v in args.size.lower().split("x"))
    except ValueError:
        print(f"error: --size must look like 352x288, got {args.size!r}", file=sys.stderr)
        return 2
    clip = synth(args.out, seed=args.seed, frames=args.frames, size=(width, height), weather=args.weather)
    print(f"{clip.video}\n  ground truth: {clip.truth_json.name}, {clip.objects.name}, {clip.gt_mot.name}")
    print(f"  run it: topview run {clip.video} --detector 'replay:auto?noise=0.03&miss=0.1'")
    return 0


def _load_manifest_or_default(path: Path):
    """The manifest; the built-in defaults when the default ./data_manifest.yaml is absent."""
    from topview.io.manifest import load_manifest, parse_manifest

    if not path.exists() and path == Path("data_manifest.yaml"):
        log.warning("no ./data_manifest.yaml; using built-in defaults (no cameras known)")
        return parse_manifest({})
    return load_manifest(path)


def _frame_and_tracks(path: str, manifest, max_frames: int | None, with_tracks: bool, detect_still: bool = False,
                      with_motion: bool = True):
    """A still or a clip's median background (the scene without its traffic and noise, as the pipeline
    calibrates on), and (for clips, when asked) its ByteTrack tracks and, with ``with_motion``, the features
    followed on its vehicles (:class:`~topview.vp.motion.FeatureTracer`), else None. For a still: no motion,
    and no tracks, or with ``detect_still`` its detected road users as one-frame tracks (their sizes help set a
    camera's scale)."""
    from topview.io.images import read_image
    from topview.io.video import STILL_SUFFIXES, ClipReader

    if Path(path).suffix.lower() in STILL_SUFFIXES:
        image = read_image(path, allow_greyscale=True)
        if not (with_tracks and detect_still):
            return image, None, None
        from topview.detect.still import road_users_in_still

        return image, road_users_in_still(image, manifest), None
    frame = _clip_background(path).copy()
    if not with_tracks:
        return frame, None, None
    from topview.detect import make_detector
    from topview.detect.replay import for_clip as replay_for_clip
    from topview.pipeline import detect_and_track
    from topview.track import make_tracker
    from topview.vp.motion import FeatureTracer

    tracer = FeatureTracer() if with_motion else None
    with ClipReader(path) as reader:
        detector = make_detector(replay_for_clip(manifest.detector.model, path), manifest)
        tracks, _, _ = detect_and_track(reader, detector, make_tracker("bytetrack", manifest.tracker),
                                        max_frames=max_frames, tracer=tracer)
    return frame, tracks, tracer.points() if tracer is not None else None


@lru_cache(maxsize=16)
def _clip_background(path: str):
    """A clip's median background, decoded once per command: it is calibrated on, and its signature is what
    pooling checks and --save stores."""
    from topview.camera.view import clip_background

    return clip_background(path)


def _clip_signature(path: str):
    from topview.camera.view import background_signature

    return background_signature(_clip_background(path))


def _frame_and_pooled_tracks(args, manifest, with_tracks: bool, detect_still: bool = False,
                             with_motion: bool = True):
    """The first input's frame (a clip's median background), and the tracks and feature tracks of it and of
    every ``--pool`` clip (one camera), ids kept apart."""
    from topview.io.video import STILL_SUFFIXES
    from topview.vp.motion import pool_motion
    from topview.vp.tracks import pool_tracks

    pool = getattr(args, "pool", None) or []
    if pool and Path(args.input).suffix.lower() in STILL_SUFFIXES:
        raise ValueError(f"--pool pools the trajectories of clips; {args.input} is a still")
    frame, tracks, motion = _frame_and_tracks(args.input, manifest, args.max_frames, with_tracks=with_tracks,
                                              detect_still=detect_still, with_motion=with_motion)
    if not pool or not with_tracks:
        return frame, tracks, motion
    from topview.camera.view import SAME_VIEW_MIN, view_similarity

    tables = [] if tracks is None else [tracks]
    motions = [] if tracks is None else [motion]
    reference = _clip_signature(str(args.input))
    for clip in pool:
        other, more, more_motion = _frame_and_tracks(clip, manifest, args.max_frames, with_tracks=True,
                                                     with_motion=with_motion)
        if other.shape != frame.shape:
            raise ValueError(f"{clip}: {other.shape[1]}x{other.shape[0]} frames, but {args.input} is "
                             f"{frame.shape[1]}x{frame.shape[0]}: pooled clips must share one view")
        similarity = view_similarity(reference, _clip_signature(str(clip)))
        if similarity < SAME_VIEW_MIN:
            raise ValueError(f"{clip} does not show the view of {args.input} (view similarity {similarity:.2f} < "
                             f"{SAME_VIEW_MIN}: the camera was turned or zoomed); pool only clips of one view")
        if more is not None:
            tables.append(more)
            motions.append(more_motion)
    pooled_motion = pool_motion(tables, motions) if motion is not None else None
    return frame, pool_tracks(tables), pooled_motion


def _cmd_vp(args: argparse.Namespace) -> int:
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
        manifest = _load_manifest_or_default(args.manifest) if with_tracks else None
        # asked for by name, the motion is traced whatever the manifest says; for auto, as the pipeline does
        with_motion = args.method == "motion" or (args.method == "auto" and manifest.geometry.motion_vp)
        image, tracks, motion = _frame_and_pooled_tracks(args, manifest, with_tracks=with_tracks,
                                                         with_motion=with_motion)
        geometry = estimate(image, args.method, tracks=tracks, motion=motion)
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


def _cmd_camera(args: argparse.Namespace) -> int:
    import json

    import numpy as np
    import pandas as pd

    from topview.camera.select import calibrate_clip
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
        manifest = _load_manifest_or_default(args.manifest)
        if dashes is not None:
            manifest = manifest.model_copy(update={"geometry": manifest.geometry.model_copy(
                update={"lane_dashes_m": dashes})})
        camera = manifest.camera_table().get(args.camera or manifest.clip_camera_id(args.input) or "")
        frame, tracks, motion = _frame_and_pooled_tracks(args, manifest, with_tracks=True, detect_still=True,
                                                         with_motion=manifest.geometry.motion_vp)
        if tracks is None:
            tracks = pd.DataFrame(columns=["frame", "track_id", "class", "x1", "y1", "x2", "y2"])
        override = camera.calibration if camera else None
        afresh = args.pool or args.save or args.lane_width is not None or dashes is not None
        if afresh and override is not None:  # estimate afresh, not from a camera saved earlier
            override = override.without_saved_camera()
        if args.lane_width is not None:  # in range: checked above
            override = (override or CalibrationOverride()).model_copy(update={"lane_width_m": args.lane_width})
        calibration, geometry = calibrate_clip(frame, tracks, override, args.mode,
                                               class_sizes=manifest.geometry.class_sizes_m, motion=motion,
                                               dash_patterns=manifest.geometry.lane_dashes_m)
    except (ImageError, ClipError, ManifestError, ModelNotFoundError, ValueError, FileNotFoundError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    out = {**calibration.as_json(), "vp": geometry.vp.tolist(), "horizon": geometry.horizon.tolist(),
           "vp_method": geometry.method, "vp_confidence": geometry.confidence}
    stability = out.get("stability")
    if stability is not None and not stability["stable"]:
        log.warning("the focal length moves %.2fx when this view is resampled by half a pixel (%s): its distances "
                    "are uncertain%s", stability["focal_ratio"],
                    ", ".join(f"{k} {v:.0f} px" for k, v in stability["focal_px"].items()),
                    "; --save keeps it all the same" if args.save else "")
    if args.to_ground:
        try:
            pts = np.array([[float(v) for v in p.split(",")] for p in args.to_ground])
        except ValueError:
            print(f"error: --to-ground takes X,Y pixel pairs, got {args.to_ground}", file=sys.stderr)
            return 2
        out["ground"] = [[None if not np.isfinite(v) else float(v) for v in g] for g in calibration.to_ground(pts)]
    if args.save:
        error = _save_pooled_camera(args, camera, calibration, frame.shape, out)
        if error:
            print(f"error: {error}", file=sys.stderr)
            return 1
    print(json.dumps(out, default=float) if args.json else json.dumps(out, indent=2, default=float))
    return 0


def _save_pooled_camera(args, camera, calibration, shape, out: dict) -> str | None:
    """Write the estimated metric camera into the camera's manifest entry (and the view it belongs to beside
    the manifest, so that clips of another view are not forced into it); an error message, or None."""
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
              "image_size": [int(shape[1]), int(shape[0])], "pooled_clips": 1 + len(args.pool or []),
              "confidence": float(calibration.confidence),
              "lens_k": None if calibration.lens is None else float(calibration.lens.k)}
    defaults = _entry_defaults(camera)
    if Path(args.input).suffix.lower() not in STILL_SUFFIXES:
        import numpy as np

        rel = Path("calibration_views") / f"{cam_id}.npy"
        (args.manifest.parent / rel.parent).mkdir(exist_ok=True)
        np.save(args.manifest.parent / rel, _clip_signature(str(args.input)).astype(np.float16))
        values["view_signature"] = rel.as_posix()
    try:
        save_camera_overrides(args.manifest, cam_id, values, defaults=defaults)
    except ManifestError as err:
        return f"--save: {err}"
    out["saved_to"] = f"{args.manifest} cameras[id={cam_id}].calibration"
    return None


def _analytics_config(args, manifest):
    from topview.analytics.camera_day import AnalyticsConfig

    return AnalyticsConfig(cell_m=args.cell or manifest.analytics.grid_cell_m,
                           threshold_m=args.threshold or manifest.analytics.proximity_threshold_m,
                           classes=tuple(args.classes), clean=not args.no_clean)


def _cmd_analytics(args: argparse.Namespace) -> int:
    import json
    from datetime import datetime, timezone

    import geopandas as gpd
    import pandas as pd

    from topview.analytics.camera_day import analyse_camera
    from topview.analytics.positions import BNG, PositionsError, check_positions, to_bng
    from topview.analytics.proximity import EPOCH
    from topview.geo.transform import lonlat_to_bng
    from topview.io.manifest import ManifestError
    from topview.outputs.geopackage import write_geopackage

    try:
        manifest = _load_manifest_or_default(args.manifest)
        src = Path(args.positions)
        if not src.exists():
            raise PositionsError(f"{src}: no such file")
        try:
            table = pd.read_csv(src) if src.suffix.lower() in (".csv", ".txt") else pd.read_parquet(src)
        except Exception as err:  # noqa: BLE001 - pyarrow/pandas raise many types for a bad file
            raise PositionsError(f"{src}: not a readable Parquet/CSV table ({err})") from err
        pos = to_bng(check_positions(table, str(src)), args.crs)
        origin = EPOCH
        if args.start:
            origin = datetime.fromisoformat(args.start)
            origin = origin if origin.tzinfo else origin.replace(tzinfo=timezone.utc)
        cam = manifest.camera_table().get(args.camera)
        attrs = {}
        if cam is not None and cam.has_position:
            e, n = lonlat_to_bng(cam.lon, cam.lat)
            attrs = {"name": cam.name, "lon": cam.lon, "lat": cam.lat, "easting": float(e), "northing": float(n),
                     "heading_deg": cam.heading_deg}
        area = None
        if args.area:
            shapes = gpd.read_file(args.area)
            shapes = shapes.set_crs(args.crs) if shapes.crs is None else shapes
            area = shapes.to_crs(BNG).union_all()
    except (PositionsError, ManifestError, ValueError, OSError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    result = analyse_camera(pos, args.camera, origin, attrs, area, _analytics_config(args, manifest))
    out = Path(args.out)
    path = write_geopackage(out / f"{args.camera}.gpkg", result.layers,
                            {"camera_id": args.camera, "source": str(src), "input_crs": args.crs})
    result.hourly.to_csv(out / f"{args.camera}_hourly.csv", index=False)
    summary = {k: v for k, v in result.summary.items() if k not in ("lon", "lat")}
    print(json.dumps({"gpkg": str(path), **summary, "cleaning": result.cleaning.as_dict()}, indent=2, default=str))
    return 0


def _manifest_and_day(args: argparse.Namespace):
    """The ``--manifest`` and ``--date`` of a day command; (None, None) after printing why they are unusable."""
    from datetime import date

    from topview.io.manifest import ManifestError, load_manifest

    try:
        return load_manifest(args.manifest), date.fromisoformat(args.date)
    except (ManifestError, ValueError, OSError) as err:
        print(f"error: {err}", file=sys.stderr)
        return None, None


def _cmd_report(args: argparse.Namespace) -> int:
    from topview.daily import report_day

    manifest, day = _manifest_and_day(args)
    if manifest is None:
        return 2
    result, files = report_day(manifest, day, args.out, runs_root=args.runs,
                               config=_analytics_config(args, manifest))
    for p in result.problems:
        print(f"warning: {p}", file=sys.stderr)
    if result.cameras.empty:
        print(f"error: no runs with map positions on {day} under {args.runs or manifest.resolve(manifest.outputs.root)}",
              file=sys.stderr)
        return 1
    print(f"{len(result.cameras)} cameras, {int(result.cameras['contact_events'].sum())} contact events -> "
          f"{files['report.html']}")
    return 0


def _cmd_nightly(args: argparse.Namespace) -> int:
    from topview.batch.nightly import archive_problem, clips_for_day, models_problem, run_nightly, why_no_clips

    manifest, day = _manifest_and_day(args)
    if manifest is None:
        return 2
    problem = archive_problem(manifest) or models_problem(manifest)
    if problem:
        print(f"error: {problem}", file=sys.stderr)
        return 2
    clips = clips_for_day(manifest, day)
    if not clips:  # a quiet night, or a wrong date or glob: say which
        print(f"warning: {why_no_clips(manifest, day)}", file=sys.stderr)
    options = {"max_frames": args.max_frames, "blur_people": args.blur_people}
    if args.no_frames:
        options["log_frames"] = False
    if args.no_rerun:
        options["rerun"] = False

    def progress(entry):
        if not args.quiet:
            extra = entry.get("error") or entry.get("reason") or f"{entry.get('frames', 0)} frames"
            print(f"  {entry['status']:<8} {Path(entry['clip']).name}  {extra}", flush=True)

    result = run_nightly(manifest, day, args.out, engine=args.engine, workers=args.workers,
                         ray_address=args.ray_address, options=options, progress=progress, clips=clips)
    print(f"{day}: {result.done} done, {result.failed} failed, {result.skipped} skipped in {result.seconds:.0f} s"
          + (f"; report: {result.report}" if result.report else "; no report (no clip with map positions)"))
    for f in result.failures:
        print(f"  failed: {f['clip']} [{f['stage']}] {f['error']}", file=sys.stderr)
    return result.exit_code


def _cmd_archive(args: argparse.Namespace) -> int:
    import json

    from topview.io.archive import ingest
    from topview.io.manifest import ManifestError

    try:
        manifest = _load_manifest_or_default(args.manifest)
    except ManifestError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    if not args.cameras and not args.all:
        print("error: name cameras with --cameras ID ... or fetch every camera with --all", file=sys.stderr)
        return 2
    result = ingest(manifest.tfl, None if args.all else args.cameras, args.out)
    for r in result.fetched:
        print(f"  fetched   {r['camera_id']}  {r['bytes']:,} bytes -> {r['path']}")
    for r in result.unchanged:
        print(f"  unchanged {r['camera_id']}  (already archived, sha256 {r['sha256'][:12]})")
    for r in result.failed:
        print(f"  failed    {r['camera_id']}  {r['error']}", file=sys.stderr)
    print(json.dumps({"fetched": len(result.fetched), "unchanged": len(result.unchanged),
                      "failed": len(result.failed)}))
    return result.exit_code


def _cmd_calibrate(args: argparse.Namespace) -> int:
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
        frame, tracks, motion = _frame_and_tracks(str(clip), manifest, args.max_frames, with_tracks=True,
                                                  with_motion=manifest.geometry.motion_vp)
        old = camera.calibration if camera is not None and camera.calibration else CalibrationOverride()
        manual = args.z is not None or args.x is not None
        override = old.model_copy(update={"mode": "paper", "z": args.z if args.z is not None else (old.z or 1.0),
                                          "x": args.x if args.x is not None else (old.x or 0.0)}) if manual else old
        calibration, geometry = calibrate_clip(frame, tracks, override, "paper" if manual else None,
                                               class_sizes=manifest.geometry.class_sizes_m, motion=motion,
                                               dash_patterns=manifest.geometry.lane_dashes_m)
    except (ManifestError, ClipError, ModelNotFoundError, ValueError, FileNotFoundError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    heading = args.heading if args.heading is not None else (camera.heading_deg if camera is not None else None)
    units = "m" if getattr(calibration, "mode", "") != "paper" else "BEV units"
    title = (f"{args.camera}  mode {calibration.mode}"
             + (f", z {override.z:g}, x {override.x:g}" if manual else "") + f"  ({Path(clip).name})")
    if args.preview:
        draw_preview(frame, calibration, tracks, title, heading, units, out=args.preview,
                     camera_lonlat=camera.lonlat if camera else None)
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


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="topview", description="Georeferenced bird's-eye view of road users "
                                     "from uncalibrated traffic CCTV clips (TfL JamCam).",
                                     epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"topview {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="detect and track road users in clips; write tracks and a Rerun recording",
                         epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    run.add_argument("clips", nargs="+", metavar="CLIP", help="video file(s), e.g. a TfL JamCam .mp4")
    run.add_argument("--manifest", type=Path, default=Path("data_manifest.yaml"),
                     help="cameras, models and settings (default: ./data_manifest.yaml)")
    run.add_argument("--out", type=Path, default=None,
                     help="output root (default: the manifest's outputs.root, ./out unless it says otherwise)")
    run.add_argument("--detector", default=None,
                     help="model name from the manifest, an .onnx path, or replay:FILE.txt (MOT boxes)")
    run.add_argument("--tracker", choices=["bytetrack", "deepsort"], default=None,
                     help="tracker (default: the manifest's, bytetrack)")
    run.add_argument("--max-frames", type=int, default=None, help="stop after N frames")
    run.add_argument("--no-rerun", action="store_true", help="skip the .rrd recording")
    run.add_argument("--no-frames", action="store_true", help="log boxes but not the video in the recording")
    run.add_argument("--blur-people", action="store_true", help="log a copy of the video with people blurred")
    run.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    run.set_defaults(func=_cmd_run)

    syn = sub.add_parser("synth", help="render a synthetic street-camera clip with exact ground truth")
    syn.add_argument("--out", type=Path, required=True, help="folder for the clip and its truth files")
    syn.add_argument("--seed", type=int, default=0, help="scene seed: camera, layout and road users")
    syn.add_argument("--frames", type=int, default=250, help="frames at 25 fps (default 250: 10 s)")
    syn.add_argument("--size", default="352x288", help="WIDTHxHEIGHT (default 352x288, like JamCam)")
    syn.add_argument("--weather", choices=["day", "night", "rain"], default="day")
    syn.set_defaults(func=_cmd_synth)

    vp = sub.add_parser("vp", help="estimate the road vanishing point and the horizon of a still or a clip")
    vp.add_argument("input", metavar="IMAGE_OR_CLIP")
    vp.add_argument("--method", choices=["cnn", "lines", "tracks", "motion", "auto"], default="auto",
                    help="cnn: the paper's regressor; lines: LSD + RANSAC; tracks: vehicle box trajectories (clips); "
                         "motion: features followed on the vehicles (clips); auto: all evidence combined (default)")
    vp.add_argument("--manifest", type=Path, default=Path("data_manifest.yaml"))
    vp.add_argument("--max-frames", type=int, default=None, help="frames to track for tracks/motion/auto")
    vp.add_argument("--pool", nargs="+", metavar="CLIP", default=None,
                    help="more clips of the same camera (same view): their trajectories are pooled with the input's")
    vp.add_argument("--json", action="store_true", help='print {"vp": [x, y], "horizon": [a, b, c], ...}')
    vp.set_defaults(func=_cmd_vp)

    cam = sub.add_parser("camera", help="estimate the camera (focal length, height, tilt, roll, scale) of a still or "
                                        "a clip; map image points to ground metres")
    cam.add_argument("input", metavar="IMAGE_OR_CLIP")
    cam.add_argument("--mode", choices=["metric", "paper", "explicit"], default=None,
                     help="metric: automatic, in metres (default); paper: the paper's VP trapezoid with manual z/x; "
                          "explicit: the manifest's surveyed homography or point pairs")
    cam.add_argument("--manifest", type=Path, default=Path("data_manifest.yaml"))
    cam.add_argument("--camera", default=None, help="camera id (default: parsed from the file name)")
    cam.add_argument("--max-frames", type=int, default=None)
    cam.add_argument("--to-ground", nargs="+", metavar="X,Y", help="image points to map to ground metres")
    cam.add_argument("--lane-width", type=float, default=None, metavar="M",
                     help="lane width of the road in metres where its standard is known (default: the manifest's "
                          "calibration.lane_width_m, else 3.5); it scales a still's lane markings")
    cam.add_argument("--lane-dashes", nargs="+", metavar="LINE,GAP", default=None,
                     help="the road's broken-line standards in metres, e.g. 3,6 6,12 1.5,1.5 on Czech roads "
                          "(default: the manifest's geometry.lane_dashes_m, else none); their period scales the "
                          "camera along the road")
    cam.add_argument("--pool", nargs="+", metavar="CLIP", default=None,
                     help="more clips of the same camera (same view): trajectories and road-user sizes pooled")
    cam.add_argument("--save", action="store_true",
                     help="write the metric camera into the camera's manifest entry; later runs of the camera use "
                          "it instead of calibrating each clip alone")
    cam.add_argument("--json", action="store_true", help="one line of JSON")
    cam.set_defaults(func=_cmd_camera)

    def analytics_options(p):
        p.add_argument("--threshold", type=float, default=None, help="proximity threshold in metres (default: "
                       "the manifest's analytics.proximity_threshold_m, 2.0)")
        p.add_argument("--cell", type=float, default=None, help="occupancy cell size in metres (default 1.0)")
        p.add_argument("--classes", nargs="+", default=["person"], metavar="CLASS",
                       help="classes whose pairs count as contacts (default: person)")
        p.add_argument("--no-clean", action="store_true", help="skip trajectory cleaning (stitch/split/drop)")

    ana = sub.add_parser("analytics", help="occupancy grid, 2 m proximity and a GeoPackage from any table of ground "
                                           "positions (t_s, track_id, class, x, y)")
    ana.add_argument("positions", metavar="POSITIONS", help="Parquet or CSV with t_s, track_id, class, x, y (metres)")
    ana.add_argument("--camera", required=True, help="camera id (names the output; located via the manifest)")
    ana.add_argument("--out", type=Path, required=True, help="output folder")
    ana.add_argument("--crs", default="EPSG:27700", help="CRS of x, y (default EPSG:27700); output is EPSG:27700")
    ana.add_argument("--start", default=None, help="UTC time that t_s counts from (ISO; default: the Unix epoch)")
    ana.add_argument("--area", default=None, help="visible-area polygon file (GeoJSON/GPKG); default: the hull of "
                                                  "the positions")
    ana.add_argument("--manifest", type=Path, default=Path("data_manifest.yaml"))
    analytics_options(ana)
    ana.set_defaults(func=_cmd_analytics)

    rep = sub.add_parser("report", help="a day's city-scale exposure report: GeoPackages, map, CSV and HTML")
    rep.add_argument("--manifest", type=Path, required=True)
    rep.add_argument("--date", required=True, help="YYYY-MM-DD (UTC)")
    rep.add_argument("--out", type=Path, required=True, help="report folder (a <date>/ subfolder is written)")
    rep.add_argument("--runs", type=Path, default=None, help="where `topview run` wrote (default: the manifest's "
                                                             "outputs.root)")
    analytics_options(rep)
    rep.set_defaults(func=_cmd_report)

    nig = sub.add_parser("nightly", help="a day of archived clips end to end: pipeline per clip (process pool or "
                                         "Ray), GeoPackages and the city report; resumable")
    nig.add_argument("--manifest", type=Path, required=True)
    nig.add_argument("--date", required=True, help="YYYY-MM-DD (UTC): clips whose name or folder has this date")
    nig.add_argument("--out", type=Path, required=True, help="output root: runs/, report/, ledger/")
    nig.add_argument("--engine", choices=["local", "ray"], default="local")
    nig.add_argument("--workers", type=int, default=2, help="parallel clips (default 2)")
    nig.add_argument("--ray-address", default=None, help="an existing Ray cluster (default: start a local one)")
    nig.add_argument("--max-frames", type=int, default=None, help="frames per clip (default: all)")
    nig.add_argument("--no-rerun", action="store_true", help="no .rrd recordings")
    nig.add_argument("--no-frames", action="store_true", help="recordings without the video")
    nig.add_argument("--blur-people", action="store_true", help="blur people in the recordings' video")
    nig.add_argument("-q", "--quiet", action="store_true")
    nig.set_defaults(func=_cmd_nightly)

    arc = sub.add_parser("archive", help="fetch each camera's current JamCam clip and TfL's metadata into the "
                                         "archive layout (retries, timeouts, checksums)")
    arc.add_argument("--cameras", nargs="+", metavar="ID", help="camera ids, e.g. 00001.03601")
    arc.add_argument("--all", action="store_true", help="every camera in TfL's metadata")
    arc.add_argument("--out", type=Path, required=True, help="archive root: <date>/<camera>/<time>_<camera>.mp4")
    arc.add_argument("--manifest", type=Path, default=Path("data_manifest.yaml"),
                     help="the tfl: section holds the endpoints, timeout and retries")
    arc.set_defaults(func=_cmd_archive)

    cal = sub.add_parser("calibrate", help="the paper's manual tool: set z (depth stretch), x (lateral shift) and the "
                                           "heading, preview the grid and the BEV, save them into the manifest")
    cal.add_argument("camera", metavar="CAMERA", help="camera id, e.g. 00001.03601")
    cal.add_argument("--manifest", type=Path, required=True)
    cal.add_argument("--clip", default=None, help="default: the camera's first clip in the manifest's archive")
    cal.add_argument("--z", type=float, default=None, help="paper mode: depth stretch (> 0)")
    cal.add_argument("--x", type=float, default=None, help="paper mode: lateral shift")
    cal.add_argument("--heading", type=float, default=None, help="view direction, degrees clockwise from north")
    cal.add_argument("--max-frames", type=int, default=None, help="frames tracked for the preview (default: all; "
                     "the VP needs the trajectories of a whole clip)")
    cal.add_argument("--preview", type=Path, default=None, help="write the side-by-side preview PNG here")
    cal.add_argument("--save", action="store_true", help="write z, x and heading into the camera's manifest entry")
    cal.set_defaults(func=_cmd_calibrate)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO, format="%(levelname)s %(message)s")
    logging.getLogger("pyogrio").setLevel(logging.WARNING)  # one INFO line per layer written otherwise
    return args.func(args)


if __name__ == "__main__":
    raise SystemExit(main())
