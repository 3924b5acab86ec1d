"""One clip through read -> detect -> track -> write, with per-stage timings.

The stages are plain functions on plain data; this module only wires them and puts outputs on disk.
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import date
from pathlib import Path

import numpy as np
import pandas as pd

from topview.classes import VEHICLE_CLASS_IDS
from topview.detect import Detector, make_detector
from topview.detect.replay import for_clip as replay_for_clip
from topview.io.manifest import Manifest, parse_manifest
from topview.io.video import ClipReader, batched, start_time_from_name
from topview.outputs.atomic import atomic_path
from topview.outputs.rerun_log import recording_id, unplayable_video, write_recording
from topview.outputs.tables import write_tracks_mot, write_tracks_parquet
from topview.track import make_tracker
from topview.types import ClipInfo, Detections
from topview.vp.motion import FeatureTracer

log = logging.getLogger(__name__)


@dataclass
class StageTimes:
    """Wall seconds spent per stage for one clip."""

    decode_s: float = 0.0
    detect_s: float = 0.0
    track_s: float = 0.0
    geometry_s: float = 0.0
    write_s: float = 0.0
    frames: int = 0

    def as_dict(self) -> dict[str, float]:
        return {"decode_s": self.decode_s, "detect_s": self.detect_s, "track_s": self.track_s,
                "geometry_s": self.geometry_s, "write_s": self.write_s, "frames": self.frames}


@dataclass
class ClipResult:
    info: ClipInfo
    tracks: pd.DataFrame
    detections: Detections
    times: StageTimes
    out_dir: Path | None = None
    warnings: list[str] = field(default_factory=list)


def detect_and_track(reader: ClipReader, detector: Detector, tracker, max_frames: int | None = None,
                     batch_size: int = 8, on_frames: Callable[[int], None] | None = None, stride: int = 1,
                     tracer=None) -> tuple[pd.DataFrame, Detections, StageTimes]:
    """Stream a clip through a detector and a tracker; returns Tracks, all raw detections, timings.

    ``stride`` k: only every k-th frame is detected and tracked; the tracker's interpolation fills the frames
    between (keep its ``interpolate_gap_frames`` >= k - 1), so Tracks still have every frame.
    ``tracer``: a :class:`~topview.vp.motion.FeatureTracer` that follows features on the detected vehicles in
    the same frames (for the motion VP); its time counts as tracking.
    A stream that ends early (a truncated or damaged file) yields the frames before the damage: they are kept,
    and ``reader.ended_early`` says how many of how many."""
    times = StageTimes()
    found: list[Detections] = []
    frames = reader.frames(max_frames=max_frames, stride=stride, strict=False)
    while True:
        t0 = time.perf_counter()
        batch = next(batched(frames, batch_size), None)
        times.decode_s += time.perf_counter() - t0
        if batch is None:
            break
        t0 = time.perf_counter()
        dets = detector.detect([f.image_bgr for f in batch], [f.index for f in batch])
        times.detect_s += time.perf_counter() - t0
        t0 = time.perf_counter()
        for f in batch:
            here = dets.for_frame(f.index)
            tracker.update(here, f.index, f.image_bgr)
            if tracer is not None:  # features seeded on vehicles only: people walk every way
                tracer.update(f.image_bgr, f.index, here.xyxy_px[np.isin(here.class_id, VEHICLE_CLASS_IDS)])
        times.track_s += time.perf_counter() - t0
        found.append(dets)
        covered = batch[-1].index + 1 - times.frames  # frames of the clip this batch stands for
        times.frames += covered
        if on_frames:
            on_frames(covered)
    t0 = time.perf_counter()
    tracks = tracker.result(reader.info.fps)
    times.track_s += time.perf_counter() - t0
    return tracks, Detections.concatenate(found), times


def geometry_stage(clip: Path, tracks: pd.DataFrame, fps: float, camera=None, mode: str | None = None,
                   background: np.ndarray | None = None, class_sizes: dict | None = None,
                   motion: pd.DataFrame | None = None,
                   dash_patterns: list[tuple[float, float]] | None = None, lane_width_m: float | None = None,
                   view_frames: list[tuple[int, int]] | None = None) -> tuple[pd.DataFrame, dict, list[str]]:
    """VP -> camera model -> Observations (3D boxes, BEV metres, speed, map coordinates) for one clip.

    ``background``: the clip's :func:`~topview.camera.view.clip_background` when the caller has it already;
    ``class_sizes``: the manifest's ``geometry.class_sizes_m``; ``motion``: the clip's feature tracks
    (:class:`~topview.vp.motion.FeatureTracer`), for the road VP; ``dash_patterns``: the manifest's
    ``geometry.lane_dashes_m``; ``lane_width_m``: its ``geometry.lane_width_m``; ``view_frames`` ((first, last)
    spans): where the camera moved during the clip, the frames of the view to calibrate
    (:func:`~topview.camera.steady.steady_view`; ``background`` is then that view's): only their road users
    calibrate it and are placed.
    Returns the Observations table, the calibration record (saved as ``calibration.json``) and warnings.
    """
    from topview.camera.calibrate import scale_warnings
    from topview.camera.select import calibrate_clip
    from topview.camera.steady import rows_in_view
    from topview.camera.view import clip_background
    from topview.camera.visible import MAX_GROUND_M_PER_PX
    from topview.classes import MAX_SPEED_MPS
    from topview.geometry.observations import (IMPLAUSIBLE_WARN_SHARE, WALKING_BAND_MPS, WALKING_MPS,
                                               add_map_coordinates, build_observations, speed_check,
                                               walking_check)
    from topview.camera.focal_fit import focal_fit_warning
    from topview.geo.heading import compass_disagreement, heading_from_road_bearing

    warnings: list[str] = []
    # the scene without its traffic and noise: see topview.camera.view
    frame = background if background is not None else clip_background(clip)
    override = camera.calibration if camera is not None else None
    calibration, geometry = calibrate_clip(frame, rows_in_view(tracks, view_frames), override, mode,
                                           class_sizes=class_sizes, motion=rows_in_view(motion, view_frames),
                                           dash_patterns=dash_patterns, lane_width_m=lane_width_m)
    cal_evidence = getattr(calibration, "evidence", {})  # what the calibration rests on (a homography camera: none)
    camera_fit = cal_evidence.get("camera_fit")
    if camera_fit:  # a survey no camera fits: its points need a look
        warnings.append(f"camera {camera.id}'s survey (calibration.image_points / ground_points): {camera_fit}")
    stability = cal_evidence.get("stability")
    if stability is not None and not stability["stable"]:
        from topview.camera.stability import focal_copies

        refined = cal_evidence.get("focal_fit")
        warnings.append(f"the focal length moves {stability['focal_ratio']:.2f}x when the background is resampled "
                        f"by half a pixel ({focal_copies(stability)}): the view shows too few vertical edges to "
                        + (f"fix it, so the broken lines against the other sizes set it instead, "
                           f"{calibration.camera.focal_px:.0f} px (calibration.json's focal_fit)" if refined else
                           "fix it, so this clip's BEV distances are uncertain; four or more surveyed points "
                           "(calibration.image_points / ground_points) fix it"))
    if cal_evidence.get("focal_fit_ambiguous"):  # (metric cameras only)
        warnings.append(focal_fit_warning(cal_evidence, calibration.camera.focal_px))
    warnings += scale_warnings(cal_evidence)
    obs = build_observations(tracks, calibration, fps, float(geometry.vp[0]), class_sizes=class_sizes,
                             view_frames=view_frames)
    speeds = speed_check(obs)
    if speeds["implausible_share"] > IMPLAUSIBLE_WARN_SHARE:
        warnings.append(f"{speeds['implausible']} of {speeds['measured']} measured ground speeds are faster than "
                        f"their road user can move (over {MAX_SPEED_MPS['car']:g} m/s for a vehicle, "
                        f"{MAX_SPEED_MPS['person']:g} m/s for a person): this clip's "
                        "calibration is likely wrong (focal length, height or horizon); those speeds are left "
                        "unknown, and four or more surveyed points (calibration.image_points / ground_points) "
                        "fix the camera")
    speeds |= walking_check(obs)
    if speeds["walking_off"]:
        far = speeds["walking_mps"] / WALKING_MPS
        warnings.append(f"{speeds['walkers']} people walk at a median {speeds['walking_mps']:.2f} m/s under this "
                        f"clip's calibration, where people walk {WALKING_BAND_MPS[0]:g}-{WALKING_BAND_MPS[1]:g} m/s "
                        f"({WALKING_MPS:g} on ETH's annotated walkers): its distances along their paths look about "
                        f"{max(far, 1 / far):.1f}x too {'long' if far > 1 else 'short'} (the focal length or the "
                        "height); four or more surveyed points (calibration.image_points / ground_points) fix it")
    lon, lat = (camera.lon, camera.lat) if camera is not None else (None, None)
    heading = camera.heading_deg if camera is not None else None
    heading_source = "manifest" if heading is not None else None
    road_yaw = cal_evidence.get("road_yaw_deg")
    bearing_given = override is not None and override.road_bearing_deg is not None
    surveyed_pose = cal_evidence.get("map_pose")
    if surveyed_pose is not None:  # a survey in a map CRS places the camera itself
        viewed = getattr(calibration, "ground_frame", None) is not None  # a fitted camera, not a bare homography
        warnings += _pose_disagreements(camera, surveyed_pose, viewed)
        lon, lat, heading = surveyed_pose
        heading_source = f"survey (calibration.ground_crs {override.ground_crs})" if viewed else \
            f"survey (calibration.ground_crs {override.ground_crs}; no camera fits it: the grid's north, not a view)"
    elif heading is None and bearing_given:
        if road_yaw is None:  # the paper's trapezoid, or a bare homography, measures no road direction
            warnings.append(f"camera {camera.id}: calibration.road_bearing_deg is turned by the road's direction in "
                            "the view, which this clip's calibration does not measure (a metric or surveyed camera "
                            "does): BEV metres only, no map coordinates")
        else:
            heading, heading_source, problem = heading_from_road_bearing(override.road_bearing_deg,
                                                                         override.road_bearing_of, road_yaw, obs)
            if problem:
                warnings.append(f"camera {camera.id}: {problem}")
    if heading is not None and surveyed_pose is None and camera is not None:
        disagreement = compass_disagreement(heading, camera.view)
        if disagreement:
            warnings.append(f"camera {camera.id}: {disagreement}")
    frame_offset = getattr(getattr(calibration, "ground_frame", None), "offset", None)
    if surveyed_pose is None and frame_offset is not None and np.hypot(*frame_offset) > LOCAL_SURVEY_MAX_M:
        warnings.append(f"camera {camera.id}'s surveyed ground_points put it {np.hypot(*frame_offset) / 1000:.0f} km "
                        "from their origin: they look like map coordinates; set calibration.ground_crs (e.g. "
                        "EPSG:27700) to place the clip on the map from them")
    if camera is None:
        warnings.append("camera not in the manifest: no map coordinates")
    elif lon is None or lat is None:
        warnings.append(f"camera {camera.id} has no lat/lon (in the manifest or TfL's metadata): BEV metres only, "
                        "no map coordinates")
    elif heading is None and not bearing_given:
        warnings.append(f"camera {camera.id} has no heading_deg and no calibration.road_bearing_deg: "
                        "BEV metres only, no map coordinates")
    obs = add_map_coordinates(obs, lon, lat, heading)
    from topview.camera.visible import scale_m_per_px, visible_ground_polygon

    metric = mode != "paper" and getattr(calibration, "mode", "") != "paper"
    if getattr(calibration, "mode", "") == "metric":  # a survey or a homography does not rest on the VP
        from topview.vp.auto import evidence_disagreement

        doubt = evidence_disagreement(geometry, frame.shape[1], frame.shape[0])
        if doubt:
            warnings.append(doubt)
    area = visible_ground_polygon(calibration, frame.shape[1], frame.shape[0]) if metric else np.zeros((0, 2))
    # what each VP estimator said, beside what auto made of it (a user checking a camera wants both)
    evidence = {k: geometry.extra[k] for k in ("lines", "motion", "tracks", "cnn", "lines_vs_motion_deg",
                                               "track_vote_share", "lines_vs_hint_deg") if k in geometry.extra}
    record = {**calibration.as_json(), "scene": {**geometry.as_json(), "evidence": evidence}, "heading_deg": heading,
              "visible_area_bev_m": np.round(area, 3).tolist(), "speed_check": speeds,
              "scale_m_per_px": scale_m_per_px(calibration, frame.shape[1], frame.shape[0]) if metric else None,
              # observations beyond where the ground is measured: in tracks.parquet, left out of the analytics
              "positions_beyond_precision": int((obs["ground_m_per_px"] > MAX_GROUND_M_PER_PX).sum()),
              "heading_source": heading_source,
              "camera_lat": lat, "camera_lon": lon}
    return obs, record, warnings


#: a local survey frame (no ground_crs) whose origin is farther than this from the camera is likely map coordinates
LOCAL_SURVEY_MAX_M = 10_000.0
#: the manifest's camera position / heading further than these from a survey's own: say so (a wrong CRS, swapped
#: axes, or a manifest entry for another camera)
POSE_AGREEMENT_M, POSE_AGREEMENT_DEG = 100.0, 20.0


def _pose_disagreements(camera, surveyed_pose, viewed: bool = True) -> list[str]:
    """Where the manifest's own lat/lon or heading_deg disagrees with the camera a survey in a map CRS fixed
    (``viewed``: the survey fitted a camera, whose pose has a view heading; a bare homography's has none)."""
    from topview.geo.transform import lonlat_to_bng

    out = []
    lon, lat, heading = surveyed_pose
    if not viewed:  # its pose is the grid about the survey's centre: neither where the camera stands nor looks
        return out
    if camera is not None and camera.has_position:
        d = float(np.hypot(*(np.subtract(lonlat_to_bng(camera.lon, camera.lat), lonlat_to_bng(lon, lat)))))
        if d > POSE_AGREEMENT_M:
            out.append(f"camera {camera.id}: the survey (calibration.ground_crs) puts the camera {d:.0f} m from its "
                       f"lat/lon in the manifest or TfL's metadata; the survey's position is used (check the CRS "
                       "and the order of the ground_points' coordinates)")
    if camera is not None and camera.heading_deg is not None:
        turn = abs((camera.heading_deg - heading + 180) % 360 - 180)
        if turn > POSE_AGREEMENT_DEG:
            out.append(f"camera {camera.id}: the survey's view heading is {heading:.0f} deg, the manifest's "
                       f"heading_deg {camera.heading_deg:.0f} deg; the survey's is used")
    return out


def _camera_for_view(camera, manifest: Manifest, clip: Path, background: np.ndarray):
    """The camera entry, without its saved metric camera when this clip (``background``: its
    :func:`~topview.camera.view.clip_background`) shows another view than the one it was saved for (PTZ cameras
    are turned and zoomed); a warning says so."""
    cal = camera.calibration if camera is not None else None
    if cal is None or not cal.has_metric_camera or not cal.view_signature:
        return camera, []
    from topview.camera.view import SAME_VIEW_MIN, background_signature, view_similarity

    path = manifest.resolve(cal.view_signature)
    try:
        saved = np.load(path).astype(np.float32)
        similarity = view_similarity(saved, background_signature(background))
    except (OSError, ValueError) as err:
        return camera, [f"{clip.name}: saved camera's view {path} unreadable ({err}); used without the check"]
    if similarity >= SAME_VIEW_MIN:
        return camera, []
    plain = cal.without_saved_camera()
    msg = (f"{clip.name}: the view differs from the one camera {camera.id}'s saved camera belongs to (similarity "
           f"{similarity:.2f} < {SAME_VIEW_MIN}); calibrated from this clip alone")
    log.warning(msg)
    return camera.model_copy(update={"calibration": plain}), [msg]


def clip_contacts(tracks: pd.DataFrame, threshold_m: float) -> pd.DataFrame:
    """Per-frame pairs of people closer than ``threshold_m`` in the BEV (for the recording's contact view)."""
    from topview.analytics.proximity import proximity_pairs

    if "x_m" not in tracks or tracks.empty:
        return pd.DataFrame(columns=["frame", "track_a", "track_b"])
    pos = tracks[np.isfinite(tracks["x_m"])].assign(x=tracks["x_m"], y=tracks["y_m"], t_s=tracks["frame"].astype(float))
    pairs = proximity_pairs(pos, threshold_m)
    return pairs.assign(frame=pairs["t_s"].astype(np.int64))[["frame", "track_a", "track_b", "distance_m"]]


def _write_rerun(out_dir: Path, info: ClipInfo, tracks: pd.DataFrame, frames: int, log_frames: bool,
                 blur_people: bool, calibration: dict | None, camera, threshold_m: float) -> list[str]:
    """Write ``recording.rrd``; returns warnings. The video is the source clip itself, or an H.264 copy of it
    with people blurred (``blur_people``) or where the viewer cannot play the source's codec."""
    warnings = []
    video = info.path if log_frames else None
    unplayable = unplayable_video(info.path) if video is not None and not blur_people else None
    if unplayable:
        warnings.append(f"{info.path.name}: the Rerun viewer cannot play this clip's video ({unplayable}); the "
                        "recording holds an H.264 copy of it")
        log.warning(warnings[-1])
    copy = None
    if video is not None and (blur_people or unplayable):
        from topview.outputs.video import write_h264

        copy = out_dir / f".h264-{info.path.stem}.mp4"
        video = write_h264(info.path, copy, tracks if blur_people else None, max_frames=frames)
    # where the geometry stage placed the camera (a survey in a map CRS places it itself), else the manifest's
    placed = (calibration or {}).get("camera_lon"), (calibration or {}).get("camera_lat")
    lonlat = placed if None not in placed else (camera.lonlat if camera else None)
    try:
        write_recording(out_dir / "recording.rrd", clip_id=recording_id(info.camera_id, out_dir.name),
                        tracks=tracks, num_frames=frames, video_path=video, fps=info.fps, calibration=calibration,
                        contacts=clip_contacts(tracks, threshold_m), camera_lonlat=lonlat,
                        size=(info.width, info.height))
    finally:
        if copy is not None:
            copy.unlink(missing_ok=True)
    return warnings


def clip_output_dir(out_root: Path, info: ClipInfo, day: date | None = None) -> Path:
    """``<out>/<camera>/<clip stem>``; a clip whose name carries no start time gets its archive day (``day``) in
    front, so the same file name on two days (``2026-12-12/00001.03601/0001.mp4``) cannot overwrite each other."""
    stem = info.path.stem
    if day is not None and start_time_from_name(stem) is None:
        stem = f"{day:%Y-%m-%d}_{stem}"
    return Path(out_root) / (info.camera_id or "unknown_camera") / stem


def run_clip(clip: Path | str, manifest: Manifest | None = None, out_root: Path | str = "out",
             detector: str | Detector | None = None, tracker: str | None = None, max_frames: int | None = None,
             write_rerun: bool | None = None, log_frames: bool | None = None,
             on_frames: Callable[[int], None] | None = None, geometry: bool = True,
             run_keys: dict | None = None, blur_people: bool = False) -> ClipResult:
    """Run one clip end to end and write ``<out>/<camera id>/<clip stem>/``.

    A clip whose camera is not in the manifest still runs; the result carries a warning and its geographic
    outputs stay empty.
    """
    manifest = manifest or parse_manifest({})
    with ClipReader(clip):  # a bad clip fails here, named, before any model is loaded
        pass
    detector = detector or manifest.detector.model
    if isinstance(detector, str):
        detector = replay_for_clip(detector, clip)
    det = make_detector(detector, manifest) if isinstance(detector, str) else detector
    tracker_name = tracker or manifest.tracker.name
    stride = manifest.detector.frame_stride
    trk = make_tracker(tracker_name, manifest.tracker, models=manifest.models, frame_stride=stride)
    warnings: list[str] = []
    with ClipReader(clip, camera_id=manifest.clip_camera_id(clip)) as reader:
        info = reader.info
        camera = manifest.camera_table().get(info.camera_id) if info.camera_id else None
        for cam_id, problem in manifest.camera_problems:
            if cam_id is not None and cam_id == info.camera_id:
                warnings.append(f"{info.path.name}: camera {cam_id}'s entry in the manifest is left out ({problem}): "
                                "this clip ran without it, on TfL's metadata alone")
                log.warning(warnings[-1])
        if camera is None:
            msg = (f"{info.path.name}: camera {info.camera_id or '(no id in its name or archive folder)'} is not "
                   f"in the manifest; tracking runs, geographic outputs will be empty")
            log.warning(msg)
            warnings.append(msg)
        tracer = FeatureTracer() if geometry and manifest.geometry.motion_vp else None
        tracks, dets, times = detect_and_track(reader, det, trk, max_frames=max_frames,
                                               batch_size=getattr(det, "batch_size", 8), on_frames=on_frames,
                                               stride=stride, tracer=tracer)
        if reader.ended_early is not None:
            decoded, wanted = reader.ended_early
            warnings.append(f"{info.path.name}: truncated or corrupt stream: decoded {decoded} of {wanted} frames "
                            f"stated by the container, then the decoder stopped; the outputs cover those {decoded}")
            log.warning(warnings[-1])
        if tracer is not None and tracer.stopped_at is not None:
            warnings.append(f"{info.path.name}: the motion VP's features were followed up to frame "
                            f"{tracer.stopped_at} only (geometry.motion_vp holds at most {tracer.max_points:,} "
                            f"positions)")
    calibration = None
    if geometry and not len(tracks):
        warnings.append(f"{info.path.name}: no road user was tracked in its {times.frames} frames: "
                        "nothing to place, so no calibration.json (an empty road, or the detector sees nothing "
                        "at this size or light)")
    if geometry and len(tracks):
        t0 = time.perf_counter()
        from topview.camera.steady import steady_view
        from topview.camera.view import clip_background

        try:
            steady = steady_view(info.path, max_frames=times.frames)
            if steady.interrupted:
                warnings.append(steady.warning(info.path.name))
                log.warning(warnings[-1])
            if steady.usable:
                # decoded once: the view check and the calibration share it
                background = steady.background if steady.interrupted else clip_background(info.path)
                camera, view_warnings = _camera_for_view(camera, manifest, info.path, background)
                warnings += view_warnings
                tracks, calibration, geo_warnings = geometry_stage(
                    info.path, tracks, info.fps, camera, background=background,
                    class_sizes=manifest.geometry.class_sizes_m, dash_patterns=manifest.geometry.lane_dashes_m,
                    lane_width_m=manifest.geometry.lane_width_m, motion=tracer.points() if tracer else None,
                    view_frames=steady.spans if steady.interrupted else None)
                warnings += geo_warnings
                if steady.interrupted:
                    calibration["steady_view"] = steady.as_json()
        except (ValueError, np.linalg.LinAlgError) as err:  # ClipError is a ValueError
            msg = f"{info.path.name}: geometry stage failed, tracks kept without BEV columns: {err}"
            log.warning(msg)
            warnings.append(msg)
        times.geometry_s = time.perf_counter() - t0
    out_dir = clip_output_dir(Path(out_root), info, manifest.clip_day(clip))
    t0 = time.perf_counter()
    out_dir.mkdir(parents=True, exist_ok=True)
    meta = {"clip": str(info.path), "camera_id": info.camera_id or "", "fps": info.fps,
            "detector": getattr(det, "name", str(detector)), "tracker": tracker_name, "frames": times.frames,
            "start_time_utc": info.start_time_utc.isoformat() if info.start_time_utc else None}
    write_tracks_parquet(tracks, out_dir / "tracks.parquet", metadata={"topview": json.dumps(meta)})
    write_tracks_mot(tracks, out_dir / "tracks.mot.txt")
    if calibration is not None:
        with atomic_path(out_dir / "calibration.json") as tmp:
            tmp.write_text(json.dumps(calibration, indent=2, default=float))
    if write_rerun if write_rerun is not None else manifest.outputs.rerun:
        frames_on = log_frames if log_frames is not None else manifest.outputs.log_frames
        warnings += _write_rerun(out_dir, info, tracks, times.frames, frames_on, blur_people, calibration, camera,
                                 manifest.analytics.proximity_threshold_m)
    times.write_s = time.perf_counter() - t0
    with atomic_path(out_dir / "run.json") as tmp:  # last: its presence means the clip's outputs are complete
        tmp.write_text(json.dumps({**meta, **(run_keys or {}), "times": times.as_dict(), "warnings": warnings,
                                   "observations": len(tracks),
                                   "tracks": int(tracks["track_id"].nunique())}, indent=2))
    return ClipResult(info, tracks, dets, times, out_dir, warnings)
