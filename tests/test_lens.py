"""Lens distortion: the division model's two directions, its estimate from one frame (synthetic and real
frames seen through a known lens), and a metric calibration through it."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from conftest import CLIP_03601, DATA, needs_data
from test_vp import rendered, synthetic_tracks
from topview.camera.lens import DivisionLens, bounds, box_edge_points, estimate_lens


@pytest.mark.parametrize("k", [-1.0, -0.5, -0.1, 0.2])
def test_division_lens_round_trips_and_keeps_the_edge_midpoints(k):
    lens = DivisionLens(k, 352, 288)
    u, v = np.meshgrid(np.linspace(0, 351, 23), np.linspace(0, 287, 19))
    frame = np.column_stack([u.ravel(), v.ravel()])
    canvas = lens.to_canvas(frame)
    ok = np.isfinite(canvas).all(1)
    assert ok.mean() > 0.9  # only a strong fisheye's corners fold over
    np.testing.assert_allclose(lens.to_frame(canvas[ok]), frame[ok], atol=1e-6)
    # the canvas is as much larger as the frame's left and right edge midpoints move out, so they land on its
    # edges and its middle keeps the frame's scale
    cw, ch = lens.canvas_size
    assert abs(cw / 352 - lens.zoom) < 0.01 and (cw > 352) == (k < 0)
    np.testing.assert_allclose(lens.to_canvas([[0, 144], [352, 144]]), [[0, ch / 2], [cw, ch / 2]], atol=1e-9)
    step = lens.to_canvas([[176.0, 144.0], [177.0, 144.0]])
    assert abs(np.diff(step[:, 0])[0] - 1.0) < 0.01
    # and the forward model (what the lens shows of a pinhole image) is to_canvas' inverse up to that scale
    p = np.array([[60.0, 50.0], [300.0, 250.0], [176.0, 144.0]])
    back = lens.to_canvas(lens.pinhole_to_frame(p))
    np.testing.assert_allclose((back - [cw / 2, ch / 2]) / lens.pinhole_scale + [176, 144], p, atol=1e-6)


def test_boxes_move_onto_the_canvas_and_none_is_no_error():
    lens = DivisionLens(-0.5, 352, 288)
    assert lens.boxes_to_canvas(np.zeros((0, 4))).shape == (0, 4)
    box = lens.boxes_to_canvas([[20.0, 30.0, 60.0, 90.0], [150.0, 120.0, 200.0, 160.0]])
    # a box near the corner grows on the canvas (the rim is stretched), one at the centre barely moves
    assert (box[0, 2] - box[0, 0]) > 1.2 * 40 and abs((box[1, 2] - box[1, 0]) / lens.pinhole_scale - 50) < 3


def test_barrel_lens_bends_straight_canvas_lines_outward():
    lens = DivisionLens(-0.5, 352, 288)
    line = lens.polyline_to_frame([0.0, 1.0, -60.0])  # the canvas row y = 60, above the centre
    assert np.isfinite(line).all()
    # on the frame its middle (nearest the centre column) lies farther out (higher) than its ends
    mid = line[np.argmin(np.abs(line[:, 0] - 176)), 1]
    assert mid < line[0, 1] - 5 and mid < line[-1, 1] - 5


@pytest.mark.parametrize("seed", [21, 24, 26])
def test_the_lens_of_a_rendered_scene_is_recovered_and_a_pinhole_is_left_alone(seed):
    img, _ = rendered(seed)
    h, w = img.shape[:2]
    pinhole = estimate_lens(img)
    assert not pinhole.applied and abs(pinhole.k) <= 0.05, pinhole
    for k in (-0.4, -0.8):
        found = estimate_lens(DivisionLens(k, w, h).distort_pinhole_image(img))
        # measured: k exactly, or one 0.05 grid step toward 0 at -0.8
        assert found.applied and abs(found.k - k) <= 0.05 + 1e-9, (k, found)
        assert found.interval[0] <= found.k <= found.interval[1] < 0


def test_a_blank_frame_gives_no_lens_and_says_why():
    found = estimate_lens(np.full((288, 352, 3), 90, np.uint8))
    assert not found.applied and found.k == 0.0 and "chord pairs" in found.reason


@needs_data
def test_real_frames_seen_through_a_known_lens():
    from topview.camera.view import clip_background

    frame = clip_background(CLIP_03601)
    h, w = frame.shape[:2]
    assert not estimate_lens(frame).applied  # a near-pinhole JamCam
    for k in (-0.4, -0.6):
        found = estimate_lens(DivisionLens(k, w, h).distort_pinhole_image(frame))
        assert found.applied and abs(found.k - k) <= 0.05 + 1e-9, (k, found)
    # BrnoCompSpeed's 1080p highway cameras: pinholes (their calibration fitted to the truth is one); the
    # estimate stays within 0.15 of 0 on all 12 views and none is corrected
    for view in ("session0_center", "session3_right"):
        screen = cv2.imread(str(DATA / "brnocompspeed" / "dataset" / view / "screen.png"))
        found = estimate_lens(screen)
        assert not found.applied and abs(found.k) <= 0.15 + 1e-9, (view, found)


def _distorted_boxes(lens, tracks):
    """The boxes as the lens would show them: the box bounding each pinhole box's edges carried through it."""
    edges = box_edge_points(tracks[["x1", "y1", "x2", "y2"]].to_numpy(float), 9)
    out = tracks.copy()
    out[["x1", "y1", "x2", "y2"]] = bounds(lens.pinhole_to_frame(edges.reshape(-1, 2)).reshape(edges.shape))
    return out


def test_a_metric_calibration_through_a_lens_puts_ground_points_back():
    """Synthetic scenes seen through a k = -0.5 lens: calibrated automatically, the lens is found and corrected,
    and distances between ground points of the frame come out near the truth; a pinhole calibration of the same
    views does not come close."""
    from topview.camera.select import calibrate_clip

    through, as_pinhole = [], []
    for seed in (21, 22, 23, 24):
        img, scene = rendered(seed, frame=0)
        cam = scene.camera
        lens = DivisionLens(-0.5, cam.width, cam.height)
        frame = lens.distort_pinhole_image(img)
        tracks = _distorted_boxes(lens, synthetic_tracks(scene).assign(t_s=lambda d: d["frame"] / 25.0))
        cal, _ = calibrate_clip(frame, tracks, mode="metric")
        assert cal.lens is not None and abs(cal.lens.k + 0.5) <= 0.05, (seed, cal.evidence.get("lens_estimate"))
        # measured: the focal length within 0.6-6.6% on the four
        assert abs(cal.camera.focal_px / cal.lens.pinhole_scale / cam.focal_px - 1) < 0.10, seed
        # true ground points 8-40 m ahead, seen through the lens
        g = np.array([[x, y, 0.0] for x in (-6.0, -2.0, 2.0, 6.0) for y in (8.0, 15.0, 25.0, 40.0)])
        px, depth = cam.project(g)
        keep = (depth > 0) & (px[:, 0] > 0) & (px[:, 0] < cam.width) & (px[:, 1] > 0) & (px[:, 1] < cam.height)
        seen = lens.pinhole_to_frame(px[keep])
        truth = cam.ground_from_image(px[keep])

        def pair_error(calibration):
            est = calibration.to_ground(seen)
            i, j = np.triu_indices(len(est), 1)
            true_d = np.linalg.norm(truth[i] - truth[j], axis=1)
            return np.nanmedian(np.abs(np.linalg.norm(est[i] - est[j], axis=1) - true_d) / true_d)

        through.append(pair_error(cal))
        pinhole, _ = calibrate_clip(frame, tracks, mode="metric", lens="off")
        as_pinhole.append(pair_error(pinhole))
        # the frame <-> ground round trip holds through the lens, and the record says which lens was used
        np.testing.assert_allclose(cal.to_image(cal.to_ground(seen)), seen, atol=1e-6)
        record = json.loads(json.dumps(cal.as_json()))
        assert record["lens"]["k"] == cal.lens.k and record["lens_estimate"]["applied"]
    # measured: median pair-distance error 2.7-7.7% (median 3.0%) through the lens, 12-319% (median 98%) as a
    # pinhole; the boxes here bound the bent box edges, a little larger than the objects' own (the scale's share)
    assert np.median(through) < 0.06 and np.median(as_pinhole) > 5 * np.median(through), (through, as_pinhole)


def test_the_manifest_can_set_the_lens_or_force_a_pinhole():
    from topview.camera.select import calibrate_clip
    from topview.io.manifest import CalibrationOverride

    img, scene = rendered(22, frame=0)
    cam = scene.camera
    frame = DivisionLens(-0.5, cam.width, cam.height).distort_pinhole_image(img)
    tracks = synthetic_tracks(scene).assign(t_s=lambda d: d["frame"] / 25.0).iloc[:0]
    given, _ = calibrate_clip(frame, tracks, CalibrationOverride(lens_k=-0.45), mode="metric")
    assert given.lens.k == -0.45 and "manifest" in given.evidence["lens_estimate"]["reason"]
    pinhole, _ = calibrate_clip(frame, tracks, CalibrationOverride(lens_k=0.0), mode="metric")
    assert pinhole.lens is None and pinhole.as_json()["lens"] is None
    with pytest.raises(ValueError):
        CalibrationOverride(lens_k=-3.0)  # outside the division model's useful range
