"""Render a scene to an H.264 MP4 like a JamCam clip, with exact ground truth beside it.

Files written for ``<stem>.mp4``:
  ``<stem>.truth.json``      camera (K, R, centre, height, tilt, roll, yaw), road VP, cross VP, horizon, geo pose
  ``<stem>.objects.parquet`` one row per frame and visible object (columns in docs/outputs.md)
  ``<stem>.gt.txt`` / ``<stem>.gt_attrs.csv``   visible boxes in MOT format, and their classes (for replay)
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from datetime import datetime, timedelta, timezone
from pathlib import Path

import cv2
import numpy as np
import pandas as pd

from topview.geo.transform import bev_to_bng, bng_to_lonlat, lonlat_to_bng
from topview.outputs.atomic import atomic_path
from topview.synth.geometry3d import box_corners
from topview.synth.render import Renderer, visible_boxes
from topview.synth.scene import Scene, make_scene

MIN_VISIBLE_PX = 12.0  # an object needs this many visible pixels to count as seen


@dataclass(frozen=True)
class GeoPose:
    camera_id: str
    name: str
    lat: float
    lon: float
    heading_deg: float  # the camera's view direction, clockwise from grid north


@dataclass
class SynthClip:
    video: Path
    truth_json: Path
    objects: Path
    gt_mot: Path
    scene: Scene


def camera_look(image: np.ndarray, weather: str, rng: np.random.Generator, text: tuple[str, str]) -> np.ndarray:
    """Weather look, sensor noise and JamCam-like burned-in text."""
    img = image.astype(np.float32)
    if weather == "rain":
        img = img * 0.75 + 45
        streaks = np.zeros(image.shape[:2], np.float32)
        h, w = streaks.shape
        n = 140
        x0, y0 = rng.uniform(0, w, n), rng.uniform(-10, h, n)
        for x, y in zip(x0.astype(int), y0.astype(int)):
            cv2.line(streaks, (x, y), (x - 2, y + 9), 1.0, 1)
        img += 55 * cv2.GaussianBlur(streaks, (3, 3), 0)[..., None]
        img = cv2.GaussianBlur(img, (0, 0), 0.7)
    img += rng.normal(0, 2.5 if weather == "day" else 4.0, img.shape)
    out = np.clip(img, 0, 255).astype(np.uint8)
    for (x, y), s in (((4, 12), text[0]), ((4, out.shape[0] - 6), text[1])):
        (tw, th), _ = cv2.getTextSize(s, cv2.FONT_HERSHEY_SIMPLEX, 0.4, 1)
        cv2.rectangle(out, (x - 2, y - th - 3), (x + tw + 2, y + 3), (40, 40, 40), -1)
        cv2.putText(out, s, (x, y), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (230, 230, 230), 1, cv2.LINE_AA)
    return out


def render_clip(scene: Scene, out_dir: Path | str, pose: GeoPose, start_utc: datetime | None = None,
                crf: int = 26) -> SynthClip:
    """Render ``scene`` to ``out_dir`` and write its ground truth."""
    import av  # lazy: only the renderer encodes video

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    start_utc = start_utc or datetime(2026, 6, 1, 12, 0, 0, tzinfo=timezone.utc)
    stem = f"{start_utc:%Y-%m-%d_%H-%M-%S}.000000_{pose.camera_id}"
    cam, n_agents = scene.camera, len(scene.agents)
    states = np.stack([a.path.states() for a in scene.agents], axis=1)  # (F, A, 3)
    renderer = Renderer(scene)
    rng = np.random.default_rng(scene.seed + 7919)
    vis_box = np.full((scene.frames, n_agents, 4), np.nan)
    vis_px = np.zeros((scene.frames, n_agents))
    video = out_dir / f"{stem}.mp4"
    with atomic_path(video) as tmp:
        container = av.open(str(tmp), mode="w", format="mp4", options={"fflags": "+bitexact"})
        container.metadata["creation_time"] = start_utc.strftime("%Y-%m-%dT%H:%M:%S.000000Z")  # reproducible bytes
        stream = container.add_stream("libx264", rate=int(round(scene.fps)))
        stream.width, stream.height, stream.pix_fmt = cam.width, cam.height, "yuv420p"
        # no macroblock tree: its floating-point QP propagation from later frames encoded the same frames to
        # different videos from run to run in the evaluation's workers (seed 508: 3 videos in 5 runs, from frame 0
        # on; the same in 4 of 4 without it), which moved the synthetic figures by up to 0.1 m between runs
        stream.options = {"crf": str(crf), "preset": "veryfast", "x264-params": "mbtree=0"}
        stream.thread_count = 1  # fewer sources of run-to-run difference in the encoded bytes
        planes = []
        for f in range(scene.frames):
            frame = renderer.render(states[f])
            vis_box[f], vis_px[f] = visible_boxes(frame.ids, n_agents)
            small = cv2.resize(frame.image_bgr, (cam.width, cam.height), interpolation=cv2.INTER_AREA)
            when = start_utc + timedelta(seconds=f / scene.fps)
            small = camera_look(small, scene.weather, rng, (f"{when:%a %d %b %H:%M}", pose.name))
            # BGR -> I420 by OpenCV, not swscale (whose output varied from run to run, so the same scene encoded to
            # different videos), each frame's planes kept alive until the encoder is flushed: x264 keeps frames for
            # look-ahead and must not read memory a later iteration has reused
            i420 = cv2.cvtColor(small, cv2.COLOR_BGR2YUV_I420)
            planes.append(i420)
            frame_yuv = av.VideoFrame.from_ndarray(i420, format="yuv420p")
            frame_yuv.pts = f
            for packet in stream.encode(frame_yuv):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
        container.close()
    objects = _truth_table(scene, states, vis_box, vis_px, pose)
    paths = SynthClip(video, out_dir / f"{stem}.truth.json", out_dir / f"{stem}.objects.parquet",
                      out_dir / f"{stem}.gt.txt", scene)
    with atomic_path(paths.objects) as tmp:
        objects.to_parquet(tmp, index=False)
    _write_mot(objects, paths.gt_mot)
    with atomic_path(paths.truth_json) as tmp:
        tmp.write_text(json.dumps(_scene_truth(scene, pose, start_utc, video), indent=1))
    return paths


def _scene_truth(scene: Scene, pose: GeoPose, start_utc: datetime, video: Path) -> dict:
    cam = scene.camera
    e, n = lonlat_to_bng(pose.lon, pose.lat)
    lay = scene.layout
    return {
        "video": video.name, "seed": scene.seed, "fps": scene.fps, "frames": scene.frames,
        "width": cam.width, "height": cam.height, "weather": scene.weather, "start_utc": start_utc.isoformat(),
        "camera": cam.as_dict(),
        "vp_road_px": cam.vanishing_point([0, 1, 0]).tolist(),
        "vp_cross_px": cam.vanishing_point([1, 0, 0]).tolist(),
        "vp_vertical_px": cam.vanishing_point([0, 0, 1]).tolist(),
        "horizon": cam.horizon().tolist(),
        "geo": {"camera_id": pose.camera_id, "name": pose.name, "lat": pose.lat, "lon": pose.lon,
                "heading_deg": pose.heading_deg, "road_bearing_deg": (pose.heading_deg - cam.yaw_deg) % 360,
                "easting": float(e), "northing": float(n), "crs": "EPSG:27700"},
        "layout": {"lane_width_m": lay.lane_width, "lanes_each_way": lay.lanes_each_way,
                   "cycle_lane_m": lay.cycle_lane, "parking_side": lay.parking_side, "pavement_m": lay.pavement,
                   "junction_y_m": lay.junction_y, "junction_half_width_m": lay.junction_half_width},
        "close_pairs": [{"a": a + 1, "b": b + 1, "gap_m": g} for a, b, g in scene.close_pairs],
        "conventions": {
            "world": "metres, Z up, ground Z=0, road along +Y, camera at (x_m, 0, height_m)",
            "bev": "origin under the camera, +y along its ground-projected view, +x to its right",
            "corners": "bottom face front-left, front-right, rear-right, rear-left, then top face alike",
            "object_id": "1-based, stable for the whole clip", "frame": "0-based"},
    }


def _truth_table(scene: Scene, states: np.ndarray, vis_box: np.ndarray, vis_px: np.ndarray,
                 pose: GeoPose) -> pd.DataFrame:
    cam = scene.camera
    f_idx, a_idx = np.nonzero(vis_px >= MIN_VISIBLE_PX)
    st = states[f_idx, a_idx]
    sizes = np.array([a.size for a in scene.agents])[a_idx]
    corners_w = np.stack([box_corners(x, y, h, *s) for (x, y, h), s in zip(st, sizes)]) if len(st) else \
        np.zeros((0, 8, 3))
    px, depth = cam.project(corners_w.reshape(-1, 3))
    px = px.reshape(-1, 8, 2)
    in_front = (depth.reshape(-1, 8) > 0).all(1)
    amodal = np.column_stack([px[..., 0].min(1), px[..., 1].min(1), px[..., 0].max(1), px[..., 1].max(1)])
    amodal[~in_front] = np.nan
    # speed from the path profile (finite difference, m/s)
    speed_all = np.zeros(states.shape[:2])
    if scene.frames > 1:
        step = np.hypot(*np.moveaxis(np.diff(states[..., :2], axis=0), -1, 0)) * scene.fps
        speed_all[1:] = step
        speed_all[0] = step[0]
    speed = speed_all[f_idx, a_idx]
    yaw = np.radians(cam.yaw_deg)
    dx, dy = st[:, 0] - cam.x_m, st[:, 1]
    bev_x = dx * np.cos(yaw) - dy * np.sin(yaw)
    bev_y = dx * np.sin(yaw) + dy * np.cos(yaw)
    east, north = bev_to_bng(bev_x, bev_y, pose.lon, pose.lat, pose.heading_deg)
    lon, lat = bng_to_lonlat(east, north)
    road_bearing = pose.heading_deg - cam.yaw_deg
    vb = vis_box[f_idx, a_idx]
    clipped = np.clip(amodal, 0, [cam.width, cam.height, cam.width, cam.height])
    amodal_area = np.prod(np.clip(clipped[:, 2:] - clipped[:, :2], 0, None), axis=1)
    vis_area = np.prod(vb[:, 2:] - vb[:, :2], axis=1)
    return pd.DataFrame({
        "frame": f_idx.astype(np.int64), "t_s": f_idx / scene.fps, "object_id": (a_idx + 1).astype(np.int64),
        "class": [scene.agents[k].cls for k in a_idx], "kind": [scene.agents[k].kind for k in a_idx],
        "x1": vb[:, 0], "y1": vb[:, 1], "x2": vb[:, 2], "y2": vb[:, 3],
        "amodal_x1": amodal[:, 0], "amodal_y1": amodal[:, 1], "amodal_x2": amodal[:, 2], "amodal_y2": amodal[:, 3],
        "visible_px": vis_px[f_idx, a_idx], "visible_box_share": np.where(amodal_area > 0, vis_area / np.maximum(
            amodal_area, 1e-9), np.nan),
        "corners_px": list(px.reshape(-1, 16)), "footprint_world_m": list(corners_w[:, :4, :2].reshape(-1, 8)),
        "length_m": sizes[:, 0], "width_m": sizes[:, 1], "height_m": sizes[:, 2],
        "world_x_m": st[:, 0], "world_y_m": st[:, 1], "bev_x_m": bev_x, "bev_y_m": bev_y,
        "distance_m": np.hypot(bev_x, bev_y), "easting": east, "northing": north, "lon": lon, "lat": lat,
        "heading_deg": (road_bearing + np.degrees(st[:, 2])) % 360, "speed_mps": speed, "moving": speed > 0.2,
    })


def _write_mot(objects: pd.DataFrame, path: Path) -> None:
    from topview.io.mot import write_mot

    o = objects.sort_values(["frame", "object_id"], kind="stable")
    with atomic_path(path) as tmp:
        write_mot(tmp, o["frame"].to_numpy(), o["object_id"].to_numpy(), o[["x1", "y1", "x2", "y2"]].to_numpy(),
                  np.ones(len(o)))
    attrs = path.with_name(path.stem + "_attrs.csv")
    with atomic_path(attrs) as tmp:
        o[["frame", "object_id", "class", "moving"]].assign(frame=o["frame"] + 1).rename(
            columns={"object_id": "id", "class": "type"}).to_csv(tmp, index=False)


def synth(out_dir: Path | str, seed: int, frames: int = 250, size: tuple[int, int] = (352, 288),
          weather: str = "day", pose: GeoPose | None = None, start_utc: datetime | None = None) -> SynthClip:
    """Draw a scene from ``seed`` and render it (the ``topview synth`` command)."""
    scene = make_scene(seed, frames=frames, size=size, weather=weather)
    pose = pose or GeoPose(camera_id=f"90000.{seed % 100000:05d}", name=f"Synthetic camera {seed}",
                           lat=51.5101, lon=-0.1342, heading_deg=float(np.random.default_rng(seed).uniform(0, 360)))
    return render_clip(scene, out_dir, pose, start_utc)
