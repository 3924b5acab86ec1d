"""The motion VP: features followed on the vehicles (topview.vp.motion), against exact synthetic geometry and
the annotated traffic of real JamCam clips."""

import json

import cv2
import numpy as np
import pandas as pd
import pytest

from conftest import DATA, needs_data, needs_models
from topview.vp import estimate
from topview.vp.motion import (FeatureTracer, carried_by, estimate_motion, motion_segments, pool_motion,
                               trace_clip)
from topview.vp.tracks import pool_tracks
from topview.vp.types import ray_angle_deg

W, H = 352, 288
LABELLED = DATA / "jamcam_labelled"


def fan(vp, starts, length=40.0):
    """Segments from the given start points running toward ``vp`` (a straight drive seen by a pinhole)."""
    starts = np.asarray(starts, float)
    d = np.asarray(vp, float) - starts
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return np.hstack([starts, starts + length * d])


def test_the_tracer_follows_a_moving_textured_patch_inside_its_box():
    """A noise-textured square slides 3 px right and 2 px down a frame: every feature seeded inside its box
    moves with it to within a fifth of a pixel; a still background seeds none (no box there)."""
    rng = np.random.default_rng(0)
    texture = (rng.random((40, 40)) * 255).astype(np.uint8)
    background = np.full((H, W), 90, np.uint8)
    tracer = FeatureTracer()
    for f in range(10):
        img = background.copy()
        x, y = 100 + 3 * f, 80 + 2 * f
        img[y:y + 40, x:x + 40] = texture
        tracer.update(img, f, np.array([[x, y, x + 40, y + 40]], float))
    p = tracer.points()
    assert p["id"].nunique() >= 10
    first, last = p.groupby("id").first(), p.groupby("id").last()
    lived = last["frame"] - first["frame"]
    moved = last[["x", "y"]].to_numpy() - first[["x", "y"]].to_numpy()
    ok = lived.to_numpy() >= 5
    assert ok.sum() >= 10
    np.testing.assert_allclose(moved[ok] / lived.to_numpy()[ok, None], np.tile([3.0, 2.0], (ok.sum(), 1)), atol=0.2)
    assert (first["x"] >= 99).all() and (first["x"] <= 141).all()  # seeded in the box only


def test_the_tracer_stops_at_its_memory_cap_and_says_where():
    rng = np.random.default_rng(1)
    tracer = FeatureTracer(max_points=500)
    frame = (rng.random((H, W)) * 255).astype(np.uint8)
    for f in range(40):
        tracer.update(np.roll(frame, f, axis=1), f)
    held = len(tracer.points())
    assert 500 <= held < 500 + 150 and tracer.stopped_at is not None and tracer.stopped_at < 40


def test_one_vote_per_vehicle_keeps_a_crossing_bus_from_outvoting_the_road():
    """Six cars drive to the road VP, three features each; one bus crosses with forty features toward another
    VP. Feature by feature the bus wins; one vote per vehicle finds the road."""
    road, cross = np.array([180.0, -60.0]), np.array([2500.0, 40.0])
    cars = fan(road, [[60 + 40 * k + 4 * j, 250 - 3 * j] for k in range(6) for j in range(3)])
    bus = fan(cross, [[80 + 3 * j, 150 + (j % 5)] for j in range(40)])
    seg = np.vstack([cars, bus])
    vehicles = np.r_[np.repeat(np.arange(6), 3), np.full(40, 6)]
    by_vehicle = estimate_motion(seg, W, H, vehicles)
    by_feature = estimate_motion(seg, W, H)
    assert ray_angle_deg(by_vehicle.vp, road, W, H) < 0.5, by_vehicle
    assert ray_angle_deg(by_feature.vp, road, W, H) > 5, by_feature
    assert by_vehicle.extra["vehicles"] == 7 and by_vehicle.extra["agreeing_vehicles"] == pytest.approx(6, abs=0.01)


def test_lines_meeting_among_the_features_are_no_vp_of_a_camera_looking_down():
    """Features whose lines all cross in the middle of where they move (e.g. all on far vehicles near the VP)
    give no evidence, with the reason, not a VP among them."""
    seg = np.vstack([fan([176, 150], [[100 + 10 * k, 100] for k in range(16)], 80),  # moving down through y=150
                     fan([176, 150], [[100 + 10 * k, 220] for k in range(16)], 30)])
    g = estimate_motion(seg, W, H)
    assert g.confidence == 0 and "above the moving features" in g.extra["reason"], g


def test_features_are_put_on_the_smallest_vehicle_box_holding_them_halfway():
    """Feature 1 sits inside a car's box halfway through its life (not at its start, before the track is
    confirmed); feature 2 is in the car's box and in a bus's larger one: the car; feature 3 is on no box and
    motion_segments leaves it out."""
    frames = np.arange(20)
    points = pd.concat([
        pd.DataFrame({"id": 1, "frame": frames, "x": 10.0 + 3 * frames, "y": 200.0 - 2 * frames}),
        pd.DataFrame({"id": 2, "frame": frames, "x": 60.0 + 2 * frames, "y": 150.0 - 1 * frames}),
        pd.DataFrame({"id": 3, "frame": frames, "x": 300.0 + 2 * frames, "y": 50.0 - 1 * frames})])
    # halfway (frame 10) feature 1 is at (40, 180), feature 2 at (80, 140), feature 3 at (320, 40), on a person
    tracks = pd.DataFrame({"frame": [10, 10, 10], "track_id": [7, 8, 9], "class": ["car", "bus", "person"],
                           "x1": [30, 50, 280], "y1": [130, 100, 20], "x2": [90, 120, 340], "y2": [190, 195, 60]})
    assert carried_by(points, tracks).to_dict() == {1: 7, 2: 7}
    seg, vehicles = motion_segments(points, tracks, min_points=5, min_travel_px=10)
    assert len(seg) == 2 and sorted(vehicles.tolist()) == [7, 7]


def test_pooled_features_meet_the_boxes_of_their_own_clip():
    """Two clips pooled: the second clip's features are shifted by the same frame offset as its tracks, so
    each feature is still carried by its own clip's vehicle, and ids stay apart."""
    t1 = pd.DataFrame({"frame": [0, 5], "track_id": [1, 1], "class": "car", "x1": 0.0, "y1": 0.0, "x2": 50.0,
                       "y2": 50.0})
    t2 = pd.DataFrame({"frame": [0, 5], "track_id": [1, 1], "class": "car", "x1": 200.0, "y1": 0.0, "x2": 250.0,
                       "y2": 50.0})
    m1 = pd.DataFrame({"id": [0, 0], "frame": [4, 5], "x": [10.0, 11.0], "y": [10.0, 11.0]})
    m2 = pd.DataFrame({"id": [0, 0], "frame": [4, 5], "x": [210.0, 211.0], "y": [10.0, 11.0]})
    tracks, motion = pool_tracks([t1, t2]), pool_motion([t1, t2], [m1, m2])
    assert motion["id"].nunique() == 2
    owner = carried_by(motion, tracks)
    second = tracks[tracks["x1"] == 200.0]["track_id"].iloc[0]
    assert owner[motion["id"].max()] == second and owner[0] != second


def test_motion_recovers_the_synthetic_road_vp(tmp_path):
    """A rendered 4-second clip (synthetic seed 509), features seeded in its ground-truth boxes: the motion VP
    within 1.5 deg of the true one (0.4-0.5 deg median over the 12 clips of ``pipelines/evaluate_geometry.py``), and
    auto, which keeps the lines' VP it agrees with, within 0.5 deg (measured 0.17)."""
    from topview.camera.view import clip_background
    from topview.synth import synth

    clip = synth(tmp_path, 509, 100, (W, H), "day")
    objects = pd.read_parquet(clip.objects)
    tracks = objects.rename(columns={"object_id": "track_id"})[["frame", "track_id", "class", "x1", "y1", "x2",
                                                                "y2"]]
    truth = json.loads(clip.truth_json.read_text())
    true_vp = np.array(truth["vp_road_px"], float)
    motion = trace_clip(clip.video, tracks=tracks)
    g = estimate(clip_background(clip.video), "motion", tracks=tracks, motion=motion)
    assert ray_angle_deg(g.vp, true_vp, W, H) < 1.5, (g.vp, true_vp, g.extra)
    assert g.confidence > 0.2
    a = estimate(clip_background(clip.video), "auto", tracks=tracks, motion=motion)
    assert ray_angle_deg(a.vp, true_vp, W, H) < 0.5, (a.vp, true_vp, a.extra)


@pytest.fixture(scope="module")
def jamcam_07355():
    from topview.camera.view import clip_background
    from topview.detect import make_detector
    from topview.io.video import ClipReader
    from topview.pipeline import detect_and_track
    from topview.track import make_tracker

    clip = LABELLED / "videos" / "2019-06-28_13-02-51.477310_00001.07355.mp4"
    tracer = FeatureTracer()
    with ClipReader(clip) as reader:
        tracks, _, _ = detect_and_track(reader, make_detector("yolox_nano"), make_tracker("bytetrack"), tracer=tracer)
    return clip, clip_background(clip), tracks, tracer.points()


@needs_data
@needs_models
def test_motion_and_auto_agree_with_the_annotated_traffic_of_a_real_clip(jamcam_07355):
    """JamCam 07355 (Pentonville Road): against the VP of the 18 human-annotated tracks (whose own resampling
    spread is 0.9 deg), the motion VP within 3 deg (measured 1.5) and auto, which keeps the line VP agreeing
    with it, within 1 deg (measured 0.3); the box trajectories alone are 8 deg off."""
    from topview.io.mot import read_mot
    from topview.vp.tracks import estimate_tracks

    clip, frame, tracks, motion = jamcam_07355
    gt = read_mot(LABELLED / "mot_gt" / f"{clip.stem}.txt").assign(**{"class": "car"})
    reference = estimate_tracks(gt, W, H, margin_frac=0.0, edge_cut=True).vp
    m = estimate(frame, "motion", tracks=tracks, motion=motion)
    a = estimate(frame, "auto", tracks=tracks, motion=motion)
    assert ray_angle_deg(m.vp, reference, W, H) < 3.0, (m.vp, reference, m.extra)
    assert ray_angle_deg(a.vp, reference, W, H) < 1.0, (a.vp, reference, a.extra)
    assert "motion" in a.extra and a.extra["lines_vs_motion_deg"] < 5


@needs_data
@needs_models
def test_cli_motion_vp_of_a_clip_and_a_clear_error_for_a_still(tmp_path, capsys):
    from topview.cli import main

    clip = LABELLED / "videos" / "2019-06-28_13-02-51.477310_00001.07355.mp4"
    assert main(["vp", str(clip), "--method", "motion", "--max-frames", "100", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["method"] == "motion" and len(out["vp"]) == 2 and 0 <= out["confidence"] <= 1
    still = tmp_path / "still.png"
    cv2.imwrite(str(still), np.full((H, W, 3), 128, np.uint8))
    assert main(["vp", str(still), "--method", "motion"]) == 2
    assert "needs a clip" in capsys.readouterr().err


def test_features_seen_through_a_lens_are_straight_again_on_its_canvas():
    """Features driving straight toward a VP on a barrel lens' undistorted canvas run bent on the frame; moved
    back onto the canvas (points_on_canvas, as the metric calibration does) they meet at that VP again."""
    from topview.camera.lens import DivisionLens
    from topview.camera.select import points_on_canvas

    lens = DivisionLens(-0.5, W, H)
    cw, ch = lens.canvas_size
    vp = np.array([cw * 0.55, ch * 0.1])
    rows = []
    for fid, x0 in enumerate(np.linspace(cw * 0.15, cw * 0.85, 24)):
        start = np.array([x0, ch * 0.9])
        path = start + np.linspace(0, 0.6, 20)[:, None] * (vp - start)
        rows.append(pd.DataFrame({"id": fid, "frame": np.arange(20), "x": path[:, 0], "y": path[:, 1]}))
    canvas = pd.concat(rows, ignore_index=True)
    xy = lens.to_frame(canvas[["x", "y"]].to_numpy())
    on_frame = canvas.assign(x=xy[:, 0], y=xy[:, 1])
    back = points_on_canvas(on_frame, lens)
    np.testing.assert_allclose(back[["x", "y"]].to_numpy(), canvas[["x", "y"]].to_numpy(), atol=1e-3)
    seg, _ = motion_segments(back)
    g = estimate_motion(seg, cw, ch)
    assert ray_angle_deg(g.vp, vp, cw, ch) < 0.2, (g.vp, vp)
    # fitted on the frame, where the same tracks curve, their VP taken to the canvas misses
    bent, _ = motion_segments(on_frame, max_curvature=1.0)
    missed = lens.to_canvas(estimate_motion(bent, W, H).vp[None])[0]
    assert ray_angle_deg(missed, vp, cw, ch) > 1.0, missed
