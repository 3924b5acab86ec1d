"""The clip's Rerun recording: what the pipeline saw and concluded, frame by frame, with a layout to read it.

Entities (all on the ``frame`` and ``time`` timelines):
  ``camera/video``        the source clip as an AssetVideo + frame references (not re-encoded), or an H.264 copy
                          (people blurred, or a source codec the viewer cannot play)
  ``camera/boxes``        2D boxes labelled ``class #id``        ``camera/boxes3d``  3D box wireframes in the image
  ``camera/vp``, ``camera/horizon``  the road vanishing point and the horizon (static); ``camera/vp_evidence``
                          each VP estimator's own VP (lines, motion, tracks, cnn) where it found one
  ``bev/road_users``      positions in BEV metres (x right, forward drawn up)   ``bev/footprints``, ``bev/trajectories``
  ``bev/contacts``        segments between people closer than the threshold
  ``map/road_users``, ``map/tracks``, ``map/camera``   GeoPoints / GeoLineStrings (WGS84) for the map view
  ``counts/road_users``, ``counts/<class>``, ``counts/contacts``   time series
  ``calibration``         the camera used (focal length, height, tilt, their sources, confidence, stability), static
One ``RecordingStream`` per clip saved to its own file, so pool workers never share the global recording.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd

from topview.classes import CLASS_ID, ROAD_USER_CLASSES
from topview.outputs.atomic import atomic_path

CLASS_COLOURS = {"person": (230, 60, 60), "bicycle": (240, 160, 30), "car": (60, 140, 240),
                 "motorcycle": (200, 80, 220), "bus": (40, 190, 90), "truck": (250, 220, 40)}
VIDEO_ENTITY = "camera/video"
#: corner order bottom FL, FR, RR, RL, then the top face alike: a path through all 12 edges (3 retraced)
WIREFRAME = [0, 1, 2, 3, 0, 4, 5, 1, 5, 6, 2, 6, 7, 3, 7, 4]
BOXES_ENTITY = "camera/boxes"


def recording_id(camera_id: str | None, clip_stem: str) -> str:
    """A recording id Rerun accepts as an entry name (letters, digits, ``-`` and ``_``)."""
    return re.sub(r"[^A-Za-z0-9_-]", "-", f"{camera_id or 'unknown'}_{clip_stem}")


def read_recording(path: Path | str, index: str = "frame") -> pd.DataFrame:
    """Read a ``.rrd`` back with Rerun's own server: one row per ``index`` value, one column per
    ``entity:Archetype:component``. For tests and checks of written recordings."""
    import socket

    import rerun as rr

    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    with rr.server.Server(port=port, datasets={"d": [str(path)]}) as server:
        client = server.client()  # keep each handle alive until to_pandas() has run
        dataset = client.get_dataset("d")
        reader = dataset.reader(index=index)
        return reader.to_pandas()


def unplayable_video(path: Path | str) -> str | None:
    """Why Rerun's AssetVideo cannot reference ``path`` (its codec or container, e.g. MPEG-4 Part 2 "mp4v" from
    OpenCV's writer, or MJPEG in an AVI), or None when it reads the clip's frame times."""
    import rerun as rr

    try:
        rr.AssetVideo(path=str(path)).read_frame_timestamps_nanos()
    except (RuntimeError, ValueError, TypeError) as err:  # unsupported codec; unknown container (no media type)
        return str(err)
    return None


def write_recording(path: Path | str, clip_id: str, tracks: pd.DataFrame, num_frames: int,
                    video_path: Path | str | None = None, fps: float = 25.0, calibration: dict | None = None,
                    contacts: pd.DataFrame | None = None, camera_lonlat: tuple[float, float] | None = None,
                    size: tuple[int, int] | None = None) -> None:
    """Write ``recording.rrd``: video frames and labelled boxes on a ``frame`` timeline.

    Args:
        path: the ``.rrd`` to write (atomically).
        clip_id: recording id (one recording per clip).
        tracks: the Tracks table (``frame`` 0-based, ``track_id``, ``class``, ``x1..y2``).
        num_frames: frames processed; every one gets a (possibly empty) box set.
        video_path: the source clip (or an H.264 copy), logged as an AssetVideo; None logs no frames.
        calibration: the ``calibration.json`` record (VP, horizon) when the geometry stage ran.
        contacts: pair-instants (``frame, track_a, track_b``) closer than the proximity threshold.
        camera_lonlat: the camera's position for the map view.
        size: (width, height) of the frames, for the horizon line.
    """
    import rerun as rr

    rec = rr.RecordingStream("topview", recording_id=clip_id)
    with atomic_path(path) as tmp:
        rec.save(str(tmp), default_blueprint=blueprint(has_geo="lat" in tracks and tracks["lat"].notna().any()))
        rec.log("camera", rr.AnnotationContext([
            rr.AnnotationInfo(id=CLASS_ID[c], label=c, color=CLASS_COLOURS[c]) for c in ROAD_USER_CLASSES]),
            static=True)
        frames = np.arange(num_frames)
        if video_path is not None:
            asset = rr.AssetVideo(path=str(video_path))
            rec.log(VIDEO_ENTITY, asset, static=True)
            ts = asset.read_frame_timestamps_nanos()[:num_frames]
            rec.send_columns(VIDEO_ENTITY,
                             indexes=[rr.TimeColumn("frame", sequence=frames[:len(ts)]),
                                      rr.TimeColumn("time", duration=frames[:len(ts)] / fps)],
                             columns=rr.VideoFrameReference.columns_nanos(ts))
        _send_boxes(rec, tracks, num_frames, fps)
        if calibration:
            _send_scene(rec, calibration, size)
            rec.log("calibration", rr.TextDocument(calibration_markdown(calibration),
                                                   media_type=rr.MediaType.MARKDOWN), static=True)
        if "x_m" in tracks:
            _send_geometry(rec, tracks, num_frames, fps, contacts)
        if "lat" in tracks and tracks["lat"].notna().any():
            _send_map(rec, tracks, num_frames, fps, camera_lonlat)
        rec.flush()
        rec.disconnect()


def _send_boxes(rec, tracks: pd.DataFrame, num_frames: int, fps: float) -> None:
    import rerun as rr

    tracks = tracks[tracks["frame"] < num_frames].sort_values("frame", kind="stable")
    xyxy = tracks[["x1", "y1", "x2", "y2"]].to_numpy(float)
    lengths = np.bincount(tracks["frame"].to_numpy(np.int64), minlength=num_frames)[:num_frames]
    labels = (tracks["class"].astype(str) + " #" + tracks["track_id"].astype(str)).tolist()
    columns = rr.Boxes2D.columns(
        centers=(xyxy[:, :2] + xyxy[:, 2:]) / 2, half_sizes=(xyxy[:, 2:] - xyxy[:, :2]) / 2,
        labels=labels, class_ids=tracks["class"].map(CLASS_ID).to_numpy(np.uint16),
    ).partition(lengths)
    frames = np.arange(num_frames)
    rec.send_columns(BOXES_ENTITY, indexes=[rr.TimeColumn("frame", sequence=frames),
                                            rr.TimeColumn("time", duration=frames / fps)], columns=columns)
    rec.send_columns("counts/road_users", indexes=[rr.TimeColumn("frame", sequence=frames),
                                                   rr.TimeColumn("time", duration=frames / fps)],
                     columns=rr.Scalars.columns(scalars=lengths.astype(float)))


def blueprint(has_geo: bool = True):
    """Camera view with boxes beside the BEV and the map, time series below."""
    import rerun.blueprint as rrb

    right = [rrb.Spatial2DView(origin="bev", name="bird's-eye view (m, forward up)")]
    if has_geo:
        right.append(rrb.MapView(origin="map", name="map"))
    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Horizontal(rrb.Spatial2DView(origin="camera", name="camera: 2D + 3D boxes, VP, horizon"),
                           rrb.Vertical(*right), column_shares=[3, 2]),
            rrb.Horizontal(rrb.TimeSeriesView(origin="counts", name="road users and contacts per frame"),
                           rrb.TextDocumentView(origin="calibration", name="camera"), column_shares=[3, 2]),
            row_shares=[3, 1]),
        rrb.TimePanel(state="collapsed", timeline="frame", play_state="paused"),  # opens on the first frame
        collapse_panels=True)


def _timeline(frames: np.ndarray, fps: float) -> list:
    import rerun as rr

    return [rr.TimeColumn("frame", sequence=frames), rr.TimeColumn("time", duration=frames / fps)]


def _per_frame(frame: np.ndarray, num_frames: int, repeat: int = 1) -> np.ndarray:
    return np.bincount(frame.astype(np.int64), minlength=num_frames)[:num_frames] * repeat


def _send_scene(rec, calibration: dict, size: tuple[int, int] | None) -> None:
    import rerun as rr

    lens = _lens_of(calibration)
    vp = calibration.get("vp") or (calibration.get("scene") or {}).get("vp")
    if vp is not None and lens is not None:
        vp = lens.to_frame(vp)[0].tolist()  # the camera's VP is on its undistorted canvas
    if vp is not None and np.isfinite(vp).all():
        rec.log("camera/vp", rr.Points2D([vp], radii=4, colors=[(255, 0, 255)], labels=["road VP"]), static=True)
    # each estimator's own VP beside it, where it said one: a disagreement is what a reviewer looks for
    evidence = (calibration.get("scene") or {}).get("evidence") or {}
    found = [(name, e["vp"]) for name, e in evidence.items() if isinstance(e, dict) and e.get("confidence", 0) > 0]
    if found:
        pts = np.array([v for _, v in found], float)
        if lens is not None:
            pts = lens.to_frame(pts)
        ok = np.isfinite(pts).all(1)
        if ok.any():
            rec.log("camera/vp_evidence", rr.Points2D(pts[ok], radii=2, colors=[(255, 200, 0)],
                                                      labels=[f"{n} VP" for (n, _), k in zip(found, ok) if k]),
                    static=True)
    horizon = calibration.get("horizon") or (calibration.get("scene") or {}).get("horizon")
    if horizon is not None and size is not None:
        a, b, c = horizon
        if lens is not None:  # a straight horizon on the canvas is bent on the frame
            strip = lens.polyline_to_frame(horizon)
            strip = strip[np.isfinite(strip).all(1)]
            if len(strip) >= 2:
                rec.log("camera/horizon", rr.LineStrips2D([strip], colors=[(255, 0, 255)], labels=["horizon"]),
                        static=True)
        elif abs(b) > 1e-9:
            w = size[0]
            rec.log("camera/horizon", rr.LineStrips2D([[[0, -c / b], [w, -(a * w + c) / b]]], colors=[(255, 0, 255)],
                                                      labels=["horizon"]), static=True)


def calibration_markdown(calibration: dict) -> str:
    """The camera a clip was mapped with, as a reviewer reads it: what each number is and where it came from."""
    def num(key, fmt):
        v = calibration.get(key)
        return fmt.format(v) if isinstance(v, (int, float)) else "-"

    rows = [("mode", calibration.get("mode", "-")),
            ("focal length", f"{num('focal_px', '{:.0f}')} px ({calibration.get('focal_source') or '-'})"),
            ("camera height", f"{num('camera_height_m', '{:.2f}')} m ({calibration.get('scale_source') or '-'})"),
            ("tilt / roll", f"{num('tilt_deg', '{:.1f}')} / {num('roll_deg', '{:.1f}')} deg"),
            ("heading", f"{num('heading_deg', '{:.1f}')} deg ({calibration.get('heading_source') or 'none: BEV only'})"),
            ("confidence", num("confidence", "{:.2f}"))]
    if isinstance(calibration.get("along_road_rel_error"), (int, float)):
        rows.insert(3, ("stated distance error", f"{num('along_road_rel_error', '{:.0%}')} along the road (and "
                        f"speeds), {num('across_road_rel_error', '{:.0%}')} across it (focal length "
                        f"{num('focal_rel_error', '{:.0%}')}, scale {num('scale_rel_error', '{:.0%}')})"))
    stability = calibration.get("stability")
    if stability:
        from topview.camera.stability import focal_copies

        rows.insert(2, ("focal length under resampling",
                        f"{'stable' if stability['stable'] else '**unstable**: distances uncertain'}, "
                        f"{stability['focal_ratio']:.2f}x ({focal_copies(stability)})"))
    if calibration.get("lens"):
        rows.append(("lens", f"division model k = {calibration['lens']['k']:+.2f} (corrected)"))
    steady = calibration.get("steady_view")
    if steady:
        from topview.camera.steady import said_moves, said_spans

        rows.insert(1, ("**camera moved**", f"at {said_moves(steady['moved_s'])}: only frames "
                                            f"{said_spans(steady['view_frames'])} calibrated and placed"))
    return "| | |\n|---|---|\n" + "".join(f"| {k} | {str(v).replace('|', '/')} |\n" for k, v in rows)


def _lens_of(calibration: dict):
    """The lens of a ``calibration.json`` record (None for a pinhole)."""
    spec = calibration.get("lens")
    if not spec:
        return None
    from topview.camera.lens import DivisionLens

    return DivisionLens(float(spec["k"]), *(int(v) for v in spec["image_size"]))


def _send_geometry(rec, tracks: pd.DataFrame, num_frames: int, fps: float, contacts: pd.DataFrame | None) -> None:
    """3D wireframes in the image; BEV points, footprints, trajectories and contact segments."""
    import rerun as rr

    t = tracks[(tracks["frame"] < num_frames) & np.isfinite(tracks["x_m"])].sort_values("frame", kind="stable")
    frames = np.arange(num_frames)
    cls = t["class"].map(CLASS_ID).to_numpy(np.uint16)
    if "corners_px" in t and len(t):
        c = np.stack(t["corners_px"].to_numpy()).reshape(-1, 8, 2)
        ok = np.isfinite(c).all((1, 2))
        c, fr, ccls = c[ok], t["frame"].to_numpy()[ok], cls[ok]
        wire = c[:, WIREFRAME]  # one 16-point strip per box covers all 12 edges
        rec.send_columns("camera/boxes3d", indexes=_timeline(frames, fps), columns=rr.LineStrips2D.columns(
            strips=list(wire), class_ids=ccls, radii=np.full(len(c), 0.6, np.float32),
        ).partition(_per_frame(fr, num_frames)))
    # BEV: +x right, forward (+y) drawn up, so image-style y is -y_m
    xy = np.column_stack([t["x_m"].to_numpy(), -t["y_m"].to_numpy()])
    labels = (t["class"].astype(str) + " #" + t["track_id"].astype(str)).tolist()
    rec.log("bev", rr.AnnotationContext([rr.AnnotationInfo(id=CLASS_ID[k], label=k, color=CLASS_COLOURS[k])
                                         for k in ROAD_USER_CLASSES]), static=True)
    rec.send_columns("bev/road_users", indexes=_timeline(frames, fps), columns=rr.Points2D.columns(
        positions=xy, class_ids=cls, labels=labels, radii=np.full(len(xy), 0.6, np.float32),
    ).partition(_per_frame(t["frame"].to_numpy(), num_frames)))
    if "footprint_m" in t and len(t):
        fp = np.stack(t["footprint_m"].to_numpy()).reshape(-1, 4, 2)
        ok = np.isfinite(fp).all((1, 2))
        ring = fp[ok][:, [0, 1, 2, 3, 0]] * [1, -1]
        rec.send_columns("bev/footprints", indexes=_timeline(frames, fps), columns=rr.LineStrips2D.columns(
            strips=list(ring), class_ids=cls[ok]).partition(_per_frame(t["frame"].to_numpy()[ok], num_frames)))
    by_track = t.sort_values(["track_id", "frame"])
    idx = by_track.groupby("track_id").indices
    paths = np.column_stack([by_track["x_m"].to_numpy(), -by_track["y_m"].to_numpy()])
    ids = np.fromiter(idx.keys(), dtype=np.int64)
    track_cls = by_track.groupby("track_id")["class"].first().map(CLASS_ID).to_numpy(np.uint16)
    rec.log("bev/trajectories", rr.LineStrips2D([paths[i] for i in idx.values()], class_ids=track_cls,
                                                labels=[f"#{i}" for i in ids], radii=0.15), static=True)
    for name in ROAD_USER_CLASSES:
        sub = t["frame"].to_numpy()[t["class"].to_numpy() == name]
        if len(sub):
            rec.send_columns(f"counts/{name}", indexes=_timeline(frames, fps),
                             columns=rr.Scalars.columns(scalars=_per_frame(sub, num_frames).astype(float)))
    n_contacts = np.zeros(num_frames)
    if contacts is not None and len(contacts):
        key = t.set_index(["frame", "track_id"])[["x_m", "y_m"]]
        ca = key.reindex(pd.MultiIndex.from_arrays([contacts["frame"], contacts["track_a"]])).to_numpy()
        cb = key.reindex(pd.MultiIndex.from_arrays([contacts["frame"], contacts["track_b"]])).to_numpy()
        ok = np.isfinite(ca).all(1) & np.isfinite(cb).all(1)
        seg = np.stack([ca[ok], cb[ok]], 1) * [1, -1]
        fr = contacts["frame"].to_numpy()[ok]
        order = np.argsort(fr, kind="stable")
        n_contacts = _per_frame(fr, num_frames).astype(float)
        rec.send_columns("bev/contacts", indexes=_timeline(frames, fps), columns=rr.LineStrips2D.columns(
            strips=list(seg[order]), colors=np.tile(np.array([[255, 0, 0, 255]], np.uint8), (len(seg), 1)),
            radii=np.full(len(seg), 0.1, np.float32)).partition(_per_frame(fr, num_frames)))
    rec.send_columns("counts/contacts", indexes=_timeline(frames, fps), columns=rr.Scalars.columns(scalars=n_contacts))


def _send_map(rec, tracks: pd.DataFrame, num_frames: int, fps: float, camera_lonlat) -> None:
    import rerun as rr

    t = tracks[(tracks["frame"] < num_frames) & tracks["lat"].notna()].sort_values("frame", kind="stable")
    frames = np.arange(num_frames)
    colours = np.array([CLASS_COLOURS[c] for c in t["class"]], np.uint8).reshape(-1, 3)
    rec.send_columns("map/road_users", indexes=_timeline(frames, fps), columns=rr.GeoPoints.columns(
        positions=t[["lat", "lon"]].to_numpy(), colors=colours, radii=np.full(len(t), -4.0, np.float32),
    ).partition(_per_frame(t["frame"].to_numpy(), num_frames)))
    by_track = t.sort_values(["track_id", "frame"])
    ll = by_track[["lat", "lon"]].to_numpy()
    lines = [ll[i] for i in by_track.groupby("track_id").indices.values() if len(i) > 1]
    if lines:
        rec.log("map/tracks", rr.GeoLineStrings(lat_lon=lines, radii=-1.5, colors=[(80, 80, 220)]), static=True)
    if camera_lonlat is not None:
        rec.log("map/camera", rr.GeoPoints(lat_lon=[[camera_lonlat[1], camera_lonlat[0]]], radii=-8.0,
                                           colors=[(0, 0, 0)]), static=True)
