"""Synthetic scenes: the truth agrees with the camera model, with the rendered pixels, and with itself."""

import json

import cv2
import numpy as np
import pandas as pd
import pytest

from topview.cli import main
from topview.io.video import ClipReader
from topview.synth import make_scene
from topview.synth.geometry3d import box_corners
from topview.synth.render import Renderer
from topview.track.matching import iou_matrix
from topview.vp.auto import ray_angle_deg

FRAMES = 40


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    out = tmp_path_factory.mktemp("synth")
    assert main(["synth", "--out", str(out), "--seed", "5", "--frames", str(FRAMES)]) == 0
    video = next(out.glob("*.mp4"))
    truth = json.loads(video.with_suffix(".truth.json").read_text())
    objects = pd.read_parquet(video.with_suffix(".objects.parquet"))
    return video, truth, objects


def camera_from_truth(truth):
    cam = truth["camera"]
    return np.array(cam["K"]), np.array(cam["R"]), np.array(cam["center_m"])


def project(K, R, C, pts):
    cam = (pts - C) @ R.T
    uv = cam @ K.T
    return uv[:, :2] / uv[:, 2:3]


def test_clip_reads_back_with_stated_size_and_frames(clip):
    video, truth, _ = clip
    with ClipReader(video) as reader:
        assert (reader.info.width, reader.info.height) == (352, 288) == (truth["width"], truth["height"])
        assert reader.info.frame_count == FRAMES and reader.info.fps == pytest.approx(25.0)
        assert reader.info.camera_id == truth["geo"]["camera_id"]
        assert sum(1 for _ in reader.frames()) == FRAMES


def test_projecting_world_truth_reproduces_boxes(clip):
    _, truth, objects = clip
    K, R, C = camera_from_truth(truth)
    assert len(objects) > 100
    for row in objects.sample(200, random_state=0).itertuples():
        heading = np.radians(row.heading_deg - truth["geo"]["road_bearing_deg"])
        corners = box_corners(row.world_x_m, row.world_y_m, heading, row.length_m, row.width_m, row.height_m)
        px = project(K, R, C, corners)
        np.testing.assert_allclose(px.reshape(-1), row.corners_px, atol=1e-6)
        if np.isfinite(row.amodal_x1):
            amodal = [px[:, 0].min(), px[:, 1].min(), px[:, 0].max(), px[:, 1].max()]
            np.testing.assert_allclose(amodal, [row.amodal_x1, row.amodal_y1, row.amodal_x2, row.amodal_y2],
                                       atol=1e-6)
            # the visible part lies inside the projected 3D box (1 px of rasterisation slack)
            assert row.x1 >= row.amodal_x1 - 1 and row.y1 >= row.amodal_y1 - 1
            assert row.x2 <= row.amodal_x2 + 1 and row.y2 <= row.amodal_y2 + 1
        np.testing.assert_allclose(np.array(row.footprint_world_m).reshape(4, 2), corners[:4, :2], atol=1e-9)


def test_unoccluded_vehicles_fill_their_projected_box(clip):
    _, _, objects = clip
    v = objects[objects["class"].isin(["car", "bus", "truck"]) & (objects["visible_box_share"] > 0.97)]
    v = v[(v["amodal_x1"] > 0) & (v["amodal_y1"] > 0) & (v["amodal_x2"] < 352) & (v["amodal_y2"] < 288)]
    assert len(v) >= 10
    iou = np.diag(iou_matrix(v[["x1", "y1", "x2", "y2"]].to_numpy(),
                             v[["amodal_x1", "amodal_y1", "amodal_x2", "amodal_y2"]].to_numpy()))
    assert np.median(iou) > 0.9 and iou.min() > 0.75


def test_vp_and_horizon_agree_with_the_camera_model(clip):
    _, truth, _ = clip
    K, R, C = camera_from_truth(truth)
    a, b, c = truth["horizon"]
    for key in ("vp_road_px", "vp_cross_px"):
        x, y = truth[key]
        assert abs(a * x + b * y + c) / np.hypot(a, b) < 1e-6 * max(1, np.hypot(x, y))
    # the road VP is where far points along the road project to
    far = project(K, R, C, np.array([[0.0, 1e7, 0.0], [3.0, 1e7, 0.0]]))
    np.testing.assert_allclose(far, [truth["vp_road_px"]] * 2, atol=1e-2)
    # rolling the camera by r turns the horizon in the image by -r
    assert np.degrees(np.arctan2(-a, b)) == pytest.approx(-truth["camera"]["roll_deg"], abs=1e-6)


@pytest.mark.parametrize("seed", [1, 4, 7])
def test_vp_agrees_with_the_rendered_lane_lines(seed):
    """Fit lines to the white markings in the rendered pixels; they meet at the truth's road VP."""
    scene = make_scene(seed, frames=2)
    image = cv2.resize(Renderer(scene).background, (352, 288), interpolation=cv2.INTER_AREA)
    mask = (np.abs(image.astype(int) - [215, 220, 220]).max(axis=2) < 40).astype(np.uint8)
    mask[: int(scene.camera.vanishing_point([0, 1, 0])[1]) + 3] = 0  # only below the horizon
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask)
    lines = []
    for k in range(1, n):
        if stats[k, cv2.CC_STAT_AREA] < 8:
            continue
        ys, xs = np.nonzero(labels == k)
        pts = np.column_stack([xs, ys]).astype(np.float32)
        evals = np.linalg.eigvalsh(np.cov(pts.T))
        if evals[1] < 16 * max(evals[0], 1e-3):  # not elongated
            continue
        vx, vy, x0, y0 = cv2.fitLine(pts, cv2.DIST_L2, 0, 0.01, 0.01).ravel()
        lines.append(np.cross([x0, y0, 1.0], [x0 + vx, y0 + vy, 1.0]))
    assert len(lines) >= 3
    lines = np.array(lines)
    points = [np.cross(lines[i], lines[j]) for i in range(len(lines)) for j in range(i + 1, len(lines))]
    points = np.array([p[:2] / p[2] for p in points if abs(p[2]) > 1e-9])
    vp = np.median(points, axis=0)
    truth_vp = scene.camera.vanishing_point([0, 1, 0])
    assert ray_angle_deg(vp, truth_vp, 352, 288) < 1.0, (vp, truth_vp)


def test_same_seed_same_clip_and_truth(tmp_path):
    """Same seed: identical truth and rendered frames. (The H.264 bytes are not always bit-identical between
    runs of the encoder, so the decoded clips are compared, with a tolerance far below any scene difference.)"""
    runs = []
    for k in range(2):
        out = tmp_path / str(k)
        main(["synth", "--out", str(out), "--seed", "9", "--frames", "12", "--weather", "rain"])
        video = next(out.glob("*.mp4"))
        with ClipReader(video) as reader:
            frames = np.stack([f.image_bgr for f in reader.frames()]).astype(float)
        runs.append((frames, video.with_suffix(".truth.json").read_text(),
                     pd.read_parquet(video.with_suffix(".objects.parquet"))))
    assert runs[0][1] == runs[1][1]
    pd.testing.assert_frame_equal(runs[0][2], runs[1][2])
    def psnr(a, b):
        return 10 * np.log10(255 ** 2 / max(np.mean((a - b) ** 2), 1e-12))
    assert psnr(runs[0][0], runs[1][0]) > 35
    other = tmp_path / "other"
    main(["synth", "--out", str(other), "--seed", "10", "--frames", "12", "--weather", "rain"])
    with ClipReader(next(other.glob("*.mp4"))) as reader:
        different = np.stack([f.image_bgr for f in reader.frames()]).astype(float)
    assert psnr(runs[0][0], different) < 20  # another seed is another scene


def test_planted_close_pairs_are_closer_than_two_metres(clip):
    _, truth, objects = clip
    assert truth["close_pairs"]
    for pair in truth["close_pairs"]:
        a = objects[objects["object_id"] == pair["a"]].set_index("frame")
        b = objects[objects["object_id"] == pair["b"]].set_index("frame")
        both = a.index.intersection(b.index)
        if len(both):
            d = np.hypot(a.loc[both, "bev_x_m"] - b.loc[both, "bev_x_m"], a.loc[both, "bev_y_m"] - b.loc[both, "bev_y_m"])
            np.testing.assert_allclose(d, pair["gap_m"], atol=1e-6)
            assert (d < 2.0).all()


def test_geographic_truth_is_consistent(clip):
    from topview.geo import lonlat_to_bng

    _, truth, objects = clip
    e, n = lonlat_to_bng(objects["lon"].to_numpy(), objects["lat"].to_numpy())
    np.testing.assert_allclose(e, objects["easting"], atol=0.01)
    np.testing.assert_allclose(n, objects["northing"], atol=0.01)
    d = np.hypot(objects["easting"] - truth["geo"]["easting"], objects["northing"] - truth["geo"]["northing"])
    np.testing.assert_allclose(d, objects["distance_m"], atol=1e-6)


def test_bad_weather_name_is_an_error():
    with pytest.raises(ValueError, match="day, night or rain"):
        make_scene(1, weather="fog")
