"""The clip's Rerun recording: the source video (referenced, not re-encoded) and tracked 2D boxes.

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


def write_recording(path: Path | str, clip_id: str, tracks: pd.DataFrame, num_frames: int,
                    video_path: Path | str | None = None, fps: float = 25.0) -> None:
    """Write ``recording.rrd``: video frames and labelled boxes on a ``frame`` timeline.

    Args:
        path: the ``.rrd`` to write (atomically).
        clip_id: recording id (one recording per clip).
        tracks: the Tracks table (``frame`` 0-based, ``track_id``, ``class``, ``x1..y2``).
        num_frames: frames processed; every one gets a (possibly empty) box set.
        video_path: the source clip, logged as an AssetVideo; None logs no frames.
    """
    import rerun as rr

    rec = rr.RecordingStream("topview", recording_id=clip_id)
    with atomic_path(path) as tmp:
        rec.save(str(tmp))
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
    rec.send_columns("counts/road_users", indexes=[rr.TimeColumn("frame", sequence=frames)],
                     columns=rr.Scalars.columns(scalars=lengths.astype(float)))
