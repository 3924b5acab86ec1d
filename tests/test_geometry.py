"""Camera models and the BEV: round trips, a known camera's ground points, georeferencing near the camera."""


import dataclasses
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from conftest import CLIP_03601, DATA, GT_03601, ROOT, needs_data, needs_models, pipeline_module
from topview.camera.calibrate import Calibration, calibrate_metric
from topview.camera.homography import explicit_homography, paper_homography
from topview.camera.pinhole import PinholeCamera
from topview.geo import bev_to_bng, lonlat_to_bng
from topview.geometry.box3d import CLASS_SIZE_M, box_corners_world, fit_boxes, project_corners
from topview.geometry.observations import add_map_coordinates, build_observations

CAM = PinholeCamera(352, 288, 320.0, 8.0, 15.0, 0.0, 1.0)


def test_pinhole_ground_round_trip():
    ground = np.column_stack([np.linspace(-10, 10, 7), np.linspace(8, 60, 7)])
    px, depth = CAM.project(np.column_stack([ground, np.zeros(7)]))
    assert (depth > 0).all()
    np.testing.assert_allclose(CAM.ground_from_image(px), ground, atol=1e-9)
    # above the horizon there is no ground
    assert np.isnan(CAM.ground_from_image([[176, 0]])).all()


@pytest.mark.parametrize("z, x", [(1.0, 0.0), (2.5, -30.0)])
def test_paper_homography_round_trip_and_its_manual_values(z, x):
    cam = paper_homography([170, -15], 352, 288, z=z, x=x)
    px = np.array([[60.0, 270.0], [300.0, 250.0], [180.0, 150.0]])
    np.testing.assert_allclose(cam.to_image(cam.to_ground(px)), px, atol=1e-6)
    base = paper_homography([170, -15], 352, 288)
    g, g0 = cam.to_ground(px), base.to_ground(px)
    np.testing.assert_allclose(g[:, 0], g0[:, 0] + x, atol=1e-6)  # x shifts laterally
    np.testing.assert_allclose(g[:, 1], g0[:, 1] * z, atol=1e-6)  # z stretches depth
    # radial lines through the VP map to straight lines of constant lateral position
    line = np.array([[170 + t * (40 - 170), -15 + t * (270 + 15)] for t in (0.5, 0.7, 0.9)])
    assert np.ptp(base.to_ground(line)[:, 0]) < 1e-6


def test_explicit_homography_from_surveyed_points_recovers_a_known_camera():
    ground = np.array([[-5, 10], [5, 10], [6, 40], [-6, 40], [0, 25.0]])
    px, _ = CAM.project(np.column_stack([ground, np.zeros(5)]))
    cam = explicit_homography(352, 288, image_points=px, ground_points=ground)
    probe = np.array([[2.0, 15.0], [-3.0, 33.0]])
    probe_px, _ = CAM.project(np.column_stack([probe, np.zeros(2)]))
    np.testing.assert_allclose(cam.to_ground(probe_px), probe, atol=1e-6)
    with pytest.raises(ValueError, match="at least 4"):
        explicit_homography(352, 288, image_points=px[:3], ground_points=ground[:3])


def test_metric_calibration_recovers_a_known_camera_from_vps_and_boxes():
    """A synthetic street seen by CAM: cars of class size along the road, people on the pavement."""
    rng = np.random.default_rng(0)
    n = 60
    road = np.radians(12.0)  # the road runs 12 deg right of the view, so its cross direction has a finite VP
    cls = np.where(np.arange(n) % 3 == 0, "person", "car")
    xy = np.column_stack([rng.uniform(-6, 6, n), rng.uniform(10, 45, n)])
    size = np.array([CLASS_SIZE_M[c] for c in cls])
    heading = np.full(n, road)
    px = project_corners(CAM.P, box_corners_world(xy, heading, size))
    boxes = np.column_stack([px.min(1), px.max(1)])
    tracks = pd.DataFrame({"frame": 0, "track_id": np.arange(n), "class": cls, "x1": boxes[:, 0],
                           "y1": boxes[:, 1], "x2": boxes[:, 2], "y2": boxes[:, 3]})
    cal = calibrate_metric(CAM.vanishing_point([np.sin(road), np.cos(road), 0]), CAM.horizon(), 352, 288, tracks,
                           vp2=CAM.vanishing_point([np.cos(road), -np.sin(road), 0]))
    assert cal.evidence["focal_source"] == "two vanishing points"
    assert cal.evidence["road_yaw_deg"] == pytest.approx(12.0, abs=1e-6)
    assert cal.camera.focal_px == pytest.approx(320.0, rel=1e-6)
    assert cal.camera.tilt_deg == pytest.approx(15.0, abs=1e-6)
    assert cal.camera.roll_deg == pytest.approx(1.0, abs=1e-6)
    assert cal.camera.height_m == pytest.approx(8.0, rel=0.01)
    probe = np.array([[176.0, 250.0], [100.0, 200.0]])
    np.testing.assert_allclose(cal.to_ground(probe), CAM.ground_from_image(probe), rtol=0.01, atol=0.02)


def test_box_fit_finds_the_ground_position():
    xy = np.array([[2.0, 20.0], [-4.0, 35.0]])
    size = np.array([CLASS_SIZE_M["car"], CLASS_SIZE_M["bus"]])
    heading = np.array([0.1, -0.05])
    px = project_corners(CAM.P, box_corners_world(xy, heading, size))
    boxes = np.column_stack([px.min(1), px.max(1)])
    start = CAM.ground_from_image(np.column_stack([(boxes[:, 0] + boxes[:, 2]) / 2, boxes[:, 3]]))
    fit, k, rms = fit_boxes(CAM.P, boxes, heading, size, start, fit_scale=False)
    np.testing.assert_allclose(fit, xy, atol=0.01)
    assert (rms < 0.05).all()
    # the naive bottom-centre is the near edge, metres off
    assert np.linalg.norm(start - xy, axis=1).min() > 1.0


def test_georeferenced_points_lie_within_200_m_of_the_camera():
    lon, lat = -0.10443, 51.5072
    obs = pd.DataFrame({"x_m": [0.0, 10.0, -20.0, 5.0], "y_m": [5.0, 60.0, 120.0, 180.0]})
    out = add_map_coordinates(obs, lon, lat, heading_deg=355.0)
    e0, n0 = lonlat_to_bng(lon, lat)
    d = np.hypot(out["easting"] - e0, out["northing"] - n0)
    np.testing.assert_allclose(d, np.hypot(obs["x_m"], obs["y_m"]), atol=1e-6)
    assert (d < 200).all()
    # a heading of 90 deg puts the view direction due east
    e, n = bev_to_bng(0.0, 50.0, lon, lat, 90.0)
    assert e - e0 == pytest.approx(50.0) and n - n0 == pytest.approx(0.0, abs=1e-9)
    assert add_map_coordinates(obs, lon, lat, None)["easting"].isna().all()


def _car_driving_away() -> tuple[pd.DataFrame, np.ndarray]:
    """A car's boxes on CAM (25 fps, 2 s) driving away at 10 m/s 1.5 m left of the camera, and its ground points."""
    t = np.arange(50) / 25.0
    xy = np.column_stack([np.full(50, -1.5), 15 + 10 * t])
    px = project_corners(CAM.P, box_corners_world(xy, np.zeros(50), np.tile(CLASS_SIZE_M["car"], (50, 1))))
    boxes = np.column_stack([px.min(1), px.max(1)])
    return pd.DataFrame({"frame": np.arange(50), "t_s": t, "track_id": 1, "class": "car", "x1": boxes[:, 0],
                         "y1": boxes[:, 1], "x2": boxes[:, 2], "y2": boxes[:, 3]}), xy


def test_observations_on_a_known_camera_track():
    """A car driving away along the road at 10 m/s: speed, heading and position come back."""
    cal = Calibration(CAM, "metric", 1.0, {"road_yaw_deg": 0.0})
    tracks, xy = _car_driving_away()
    obs = build_observations(tracks, cal, 25.0, float(CAM.vanishing_point([0, 1, 0])[0]))
    np.testing.assert_allclose(obs[["x_m", "y_m"]].to_numpy(), xy, atol=0.05)
    assert obs["speed_mps"].iloc[15:35].median() == pytest.approx(10.0, rel=0.05)
    assert not obs["stationary"].iloc[15:35].any()
    assert obs["heading_deg"].iloc[15:35].abs().max() < 2
    assert set(obs["orientation"]) <= {"turning left", "turning right", "moving straight", "side view"}


@pytest.mark.parametrize("road_deg, expected", [(0.0, "along_road_rel_error"), (90.0, "across_road_rel_error")])
def test_each_speed_states_the_error_of_its_own_direction(road_deg, expected):
    """A car driving away, with the road along its drive or across it: its speeds state the calibration's along-road
    error (the focal length's share in full) or its across-road one (the scale's alone); none without stated
    errors, and none where the speed is unknown."""
    from topview.camera.calibrate import distance_rel_errors

    stated = {"scale_rel_error": 0.05, "focal_rel_error": 0.2, **distance_rel_errors(0.05, 0.2)}
    tracks, _ = _car_driving_away()
    vp_x = float(CAM.vanishing_point([0, 1, 0])[0])
    obs = build_observations(tracks, Calibration(CAM, "metric", 1.0, {"road_yaw_deg": road_deg, **stated}), 25.0, vp_x)
    moving = obs["speed_mps"].notna()
    assert moving.sum() > 30
    np.testing.assert_allclose(obs.loc[moving, "speed_rel_error"], stated[expected], rtol=0.01)
    assert obs.loc[~moving, "speed_rel_error"].isna().all()
    plain = build_observations(tracks, Calibration(CAM, "metric", 1.0, {"road_yaw_deg": road_deg}), 25.0, vp_x)
    assert plain["speed_rel_error"].isna().all()


def _drive(xy: np.ndarray, frame_size: tuple[int, int] | None = None) -> pd.DataFrame:
    """One car's boxes along ground points ``xy`` (25 fps) on CAM, clipped to the frame as a detector's are."""
    n = len(xy)
    px = project_corners(CAM.P, box_corners_world(xy, np.zeros(n), np.tile(CLASS_SIZE_M["car"], (n, 1))))
    boxes = np.column_stack([px.min(1), px.max(1)])
    if frame_size is not None:
        boxes = np.clip(boxes, 0, [frame_size[0], frame_size[1], frame_size[0], frame_size[1]])
    return pd.DataFrame({"frame": np.arange(n), "t_s": np.arange(n) / 25.0, "track_id": 1, "class": "car",
                         "x1": boxes[:, 0], "y1": boxes[:, 1], "x2": boxes[:, 2], "y2": boxes[:, 3]})


def test_a_car_leaving_by_the_bottom_edge_keeps_moving():
    """A car coming toward the camera at 8 m/s until its box is cut by the frame's bottom: the cut box's bottom
    is the frame's, standing still while the car drives on. Its speed is the track's last measured one, not the
    clamped edge's (which read as stationary: JamCam 07355, 48 frames of a car entering the view), and its
    position is fitted to the sides the frame does not cut (the bottom only bounds it: the car reaches past)."""
    cal = Calibration(CAM, "metric", 1.0, {"road_yaw_deg": 0.0})
    t = np.arange(100) / 25.0
    xy = np.column_stack([np.full(100, -1.5), 30 - 8 * t])
    tracks = _drive(xy, (CAM.width, CAM.height))
    cut = (tracks["y2"] >= CAM.height - 2).to_numpy()
    assert 10 < cut.sum() < 60  # the test drives the car out of the view
    obs = build_observations(tracks, cal, 25.0, float(CAM.vanishing_point([0, 1, 0])[0]))
    assert not obs["stationary"].any()
    assert obs.loc[cut, "speed_mps"].median() == pytest.approx(8.0, rel=0.1)
    err = np.hypot(*(obs[["x_m", "y_m"]].to_numpy() - xy).T)
    assert np.median(err[cut]) < 0.3 and np.median(err[~cut]) < 0.05  # measured 0.13 m; 6.7 m with the edge as foot


@pytest.mark.parametrize("name, x_m, still", [("parked", np.full(100, 8.0), True),
                                              ("edging in at 0.7 m/s", 10.5 - 0.7 * np.arange(100) / 25.0, False)])
def test_a_car_the_frame_edge_cuts_throughout_is_stationary_when_its_box_stands_still(name, x_m, still):
    """A car 16 m ahead and 8-10 m right, its box cut by the frame's right edge in every frame (0.5 px jitter on
    the sides the frame does not cut): no ground point is usable, so its speed is unknown. Parked, its box
    stands still in the image and says stationary; edging into the view at 0.7 m/s, its left side moves and it
    is not. (On the 12 synthetic scenes this and the next test's rule took the stationary flag's F1 within 40 m
    from 0.89 to 0.95, ``pipelines/evaluate_geometry.py --only synth``.)"""
    from topview.geometry.observations import STILL_IN_IMAGE

    cal = Calibration(CAM, "metric", 1.0, {"road_yaw_deg": 0.0})
    tracks = _drive(np.column_stack([x_m, np.full(100, 16.0)]), (CAM.width, CAM.height))
    assert (tracks["x2"] == CAM.width).all() and (tracks["y2"] < CAM.height - 20).all()  # cut on the right only
    sides = ["x1", "y1", "y2"]
    tracks[sides] += np.random.default_rng(0).normal(0, 0.5, (len(tracks), 3))
    obs = build_observations(tracks, cal, 25.0, float(CAM.vanishing_point([0, 1, 0])[0]))
    assert obs["speed_mps"].isna().all()
    assert (obs["stationary"] == still).all()
    assert (obs["heading_source"] == (STILL_IN_IMAGE if still else "road direction (speed unknown)")).all()


def test_a_parked_car_does_not_take_the_speed_of_its_few_frames_a_passing_car_hid():
    """The parked, edge-cut car above, but for 10 frames where a passing car hides its foot: the visible box
    comes off the edge and its bottom climbs 3 px a frame. Those 10 frames are its only usable ground points, so
    their 9 m/s used to be the whole track's speed (a synthetic scene's parked car read 11.9 m/s for 223 frames).
    Where the box, away from them, stands still, the borrowed speed gives way: stationary, speed unknown."""
    cal = Calibration(CAM, "metric", 1.0, {"road_yaw_deg": 0.0})
    tracks = _drive(np.column_stack([np.full(100, 8.0), np.full(100, 16.0)]), (CAM.width, CAM.height))
    tracks[["x1", "y1", "y2"]] += np.random.default_rng(0).normal(0, 0.5, (100, 3))
    tracks.loc[45:54, "x2"] = CAM.width - 12.0
    tracks.loc[45:54, "y2"] -= 3.0 * np.arange(1, 11)
    obs = build_observations(tracks, cal, 25.0, float(CAM.vanishing_point([0, 1, 0])[0]))
    assert obs["speed_mps"].max() > 5  # the hidden stretch still reads its (false) speed near itself
    away = (obs["frame"] < 25) | (obs["frame"] >= 75)  # beyond the +-12-frame windows that see the climb
    assert obs.loc[away, "stationary"].all() and obs.loc[away, "speed_mps"].isna().all()
    assert obs["stationary"].mean() > 0.75  # measured 0.82; none before


def test_a_track_shorter_than_the_speed_window_gets_its_mean_speed():
    """15 frames of a car at 10 m/s: too short for the +-12-frame window, measured over what it shows instead
    of being flagged stationary with no speed; 5 frames are too few and say so (NaN, not stationary)."""
    cal = Calibration(CAM, "metric", 1.0, {"road_yaw_deg": 0.0})
    vp_x = float(CAM.vanishing_point([0, 1, 0])[0])
    obs = build_observations(_drive(np.column_stack([np.full(15, -1.5), 15 + 10 * np.arange(15) / 25.0])), cal,
                             25.0, vp_x)
    assert obs["speed_mps"].to_numpy() == pytest.approx(10.0, rel=0.05)
    assert not obs["stationary"].any() and (obs["heading_source"] == "track").all()
    few = build_observations(_drive(np.column_stack([np.full(5, -1.5), 15 + 10 * np.arange(5) / 25.0])), cal,
                             25.0, vp_x)
    assert few["speed_mps"].isna().all() and not few["stationary"].any()
    assert (few["heading_source"] == "road direction (speed unknown)").all()


def test_far_ground_points_give_no_speed_and_their_precision_goes_with_the_range_squared():
    """A car driving away at 10 m/s from 15 m to 400 m, its boxes rounded to whole pixels as a detector's are:
    toward the horizon a pixel is metres of ground (``ground_m_per_px``, about range^2 / (height * focal) for a
    nearly level camera), and rounding there made speeds of hundreds of m/s (JamCam 07450 and 08926: up to
    10,000 m/s). Speeds come only from points within MAX_GROUND_M_PER_PX; beyond, the track's last measured one.
    The analytics leave the imprecise points out."""
    from topview.analytics.positions import from_observations
    from topview.camera.visible import MAX_GROUND_M_PER_PX

    cam = PinholeCamera(352, 288, 300.0, 8.0, 3.0, 0.0, 0.0)
    cal = Calibration(cam, "metric", 1.0, {"road_yaw_deg": 0.0})
    t = np.arange(0, 38.5, 1 / 25.0)
    xy = np.column_stack([np.full(len(t), 0.0), 15 + 10 * t])
    px, _ = cam.project(np.column_stack([xy, np.zeros(len(t))]))
    foot = np.round(px)  # a detector's whole pixels
    tracks = pd.DataFrame({"frame": np.arange(len(t)), "t_s": t, "track_id": 1, "class": "car", "x1": foot[:, 0] - 3,
                           "y1": foot[:, 1] - 4, "x2": foot[:, 0] + 3, "y2": foot[:, 1]})
    obs = build_observations(tracks, cal, 25.0, float(cam.vanishing_point([0, 1, 0])[0]))
    rng = np.hypot(*cal.to_ground(np.column_stack([(obs.x1 + obs.x2) / 2, obs.y2])).T)
    ratio = obs["ground_m_per_px"] / (rng ** 2 / (cam.height_m * cam.focal_px))
    assert ratio[(rng > 20) & (rng < 150)].between(0.8, 1.05).all()
    precise = (obs["ground_m_per_px"] <= MAX_GROUND_M_PER_PX).to_numpy()
    assert 0.1 < precise.mean() < 0.5  # the clip reaches well past where the ground is measured
    # every speed within 25% of the car's (without the limit: up to 65 m/s, a tenth of them over 24)
    assert obs["speed_mps"].between(7.5, 12.5).all()
    assert obs["speed_mps"][precise & (rng > 20)].median() == pytest.approx(10.0, rel=0.1)
    assert obs["speed_mps"][~precise].median() == pytest.approx(10.0, rel=0.25)  # the last measured one
    pos = from_observations(obs, "cam", "clip", 0.0, None, on_map=False)
    assert len(pos) == precise.sum() and pos["range_m"].max() < 120


def test_visible_ground_ends_where_a_pixel_is_too_much_ground():
    """The analysed ground of a low, nearly level camera stops where a pixel spans 2 m (about sqrt(2 h f) =
    69 m ahead for 8 m and 300 px, a little further toward the image's sides), short of the 80 m range; a looser
    limit reaches the range; a steep camera's ground is precise to its range."""
    from shapely import Polygon

    from topview.camera.visible import visible_ground_polygon

    def reach(cam, **kw):
        ring = visible_ground_polygon(Calibration(cam, "metric", 1.0), cam.width, cam.height, **kw)
        return float(np.hypot(ring[:, 0], ring[:, 1]).max()), Polygon(ring)

    low = PinholeCamera(352, 288, 300.0, 8.0, 3.0, 0.0, 0.0)
    near, area = reach(low)
    assert 65 < near < 78
    assert reach(low, max_m_per_px=10.0)[0] == pytest.approx(80.0, abs=0.5) and area.is_valid
    steep = PinholeCamera(352, 288, 300.0, 12.0, 30.0, 0.0, 0.0)
    assert reach(steep)[0] == reach(steep, max_m_per_px=1e9)[0]


def test_a_speed_no_road_user_can_reach_is_left_unknown_and_counted():
    """A calibration a hundred times too large makes a person walk at 130 m/s: that is no speed (NaN, the road
    direction as heading, "speed implausible") and the clip's speed check counts it."""
    from topview.geometry.observations import IMPLAUSIBLE, speed_check

    cal = Calibration(CAM, "metric", 1.0, {"road_yaw_deg": 0.0})
    tracks = _drive(np.column_stack([np.full(40, -1.5), 15 + 10 * np.arange(40) / 25.0])).assign(**{"class": "person"})
    walk = build_observations(tracks, cal, 25.0, float(CAM.vanishing_point([0, 1, 0])[0]))
    assert walk["speed_mps"].to_numpy() == pytest.approx(10.0, rel=0.1)  # a sprint, still possible
    assert speed_check(walk) == {"measured": 40, "implausible": 0, "implausible_share": 0.0}
    big = Calibration(dataclasses.replace(CAM, height_m=CAM.height_m * 13), "metric", 1.0, {"road_yaw_deg": 0.0})
    fast = build_observations(tracks, big, 25.0, float(CAM.vanishing_point([0, 1, 0])[0]))
    assert fast["speed_mps"].isna().all() and (fast["heading_source"] == IMPLAUSIBLE).all()
    assert not fast["stationary"].any()
    assert speed_check(fast) == {"measured": 40, "implausible": 40, "implausible_share": 1.0}


@needs_data
@needs_models
def test_real_far_traffic_gets_no_impossible_speed(tmp_path):
    """JamCam 07450 (Trafalgar Sq) with its automatic camera: the far side of the square lies near the horizon,
    where a pixel is tens of metres of ground, and there a car read 976 m/s before speeds were kept to the
    points the ground is measured at. Now every speed is one a road user can reach, and the far points are
    there but flagged by their precision."""
    from topview.classes import MAX_SPEED_MPS
    from topview.cli import main
    from topview.camera.visible import MAX_GROUND_M_PER_PX

    clip = DATA / "jamcam_clips" / "00001.07450-clip7.mp4"
    assert main(["run", str(clip), "--out", str(tmp_path), "--max-frames", "75", "--no-rerun", "-q"]) == 0
    obs = pd.read_parquet(next(tmp_path.glob("*/*/tracks.parquet")))
    assert (obs["ground_m_per_px"] > MAX_GROUND_M_PER_PX).any()
    limit = obs["class"].map(MAX_SPEED_MPS)
    assert not (obs["speed_mps"] > limit).any(), obs.loc[obs["speed_mps"] > limit, ["track_id", "speed_mps"]]


@needs_data
@pytest.mark.parametrize("seq, max_err", [("seq_eth", 0.03), ("seq_hotel", 0.10)])
def test_steep_real_views_keep_their_ground_shape(seq, max_err):
    """ETH/BIWI look almost straight down: the walkway's lines run up the image and meet above it, where a
    camera that looks down can have no zenith. Read as ground lines, they give a camera whose ground map keeps
    the truth's shape: pairwise distances of annotated people (obsmat / H.txt) within ``max_err`` once one scale
    is fitted (the single frame has too few people for the scale itself). Measured 1.2% / 5.9%."""
    import cv2

    from topview.camera.calibrate import unit_camera
    from topview.camera.calibrate import pick_vp2
    from topview.vp.lines import estimate_lines

    root = DATA / "opentraj_eth" / seq
    img = cv2.imread(str(root / "reference.png"))
    h, w = img.shape[:2]
    g = estimate_lines(img)
    cam, _ = unit_camera(g.vp, g.horizon, w, h, vp2=pick_vp2(g, w, h), zenith=g.extra.get("zenith"))
    obs = np.loadtxt(root / "obsmat.txt")
    obs = obs[np.isin(obs[:, 0], np.unique(obs[:, 0])[::10])]  # every 10th annotated instant
    world = obs[:, [2, 4]]
    rc = np.column_stack([world, np.ones(len(world))]) @ np.linalg.inv(np.loadtxt(root / "H.txt")).T
    ground = cam.ground_from_image(rc[:, [1, 0]] / rc[:, 2:3])
    assert np.isfinite(ground).all(), "annotated people mapped above our horizon"
    i, j = np.nonzero((obs[:, None, 0] == obs[None, :, 0]) & np.triu(np.ones((len(obs),) * 2, bool), 1))
    true = np.linalg.norm(world[i] - world[j], axis=1)
    ours = np.linalg.norm(ground[i] - ground[j], axis=1)
    ours *= np.median(true / ours)
    err = np.median(np.abs(ours - true) / np.maximum(true, 0.5))
    assert err < max_err, err


@pytest.mark.parametrize("offsets, width", [
    ([0.0, 3.5, 7.0, 10.5], 3.5),                # every marking seen
    ([0.0, 3.5, 10.5, 11.0], 3.5),               # a worn line (a 7 m gap) and a hard-shoulder line 0.5 m out
    ([-0.3, 0.0, 3.6, 7.2, 8.6], 3.6),           # a double line and a kerb
    ([0.0, 7.0, 10.5], 3.5),                     # the widest gap is two lanes, not one
])
def test_lane_period_finds_the_lane_width_among_shoulders_and_missing_lines(offsets, width):
    from topview.camera.calibrate import lane_period

    period, explained = lane_period(np.array(offsets) * 0.37)  # any unit (a unit-height camera's)
    assert period == pytest.approx(width * 0.37, rel=0.02) and explained >= 2


def test_lane_period_takes_the_lane_width_the_road_users_expect_over_a_half_lane():
    """Gaps as BrnoCompSpeed session2_left shows them without its mask (3.5 m lanes, a shoulder, an edge line and
    the far carriageway's markings): by score alone a half lane wins; where the road users' sizes expect a
    width, the lanes within 1.35x of it that explain two gaps do; an expectation no candidate meets changes
    nothing."""
    from topview.camera.calibrate import lane_period

    offsets = np.cumsum([0.0, 2.73, 3.46, 3.54, 1.84, 1.58])
    alone, _ = lane_period(offsets)
    assert alone == pytest.approx(1.75, rel=0.1)
    for near in (2.8, 3.5, 4.5):
        assert lane_period(offsets, near=near)[0] == pytest.approx(3.5, rel=0.02)
    assert lane_period(offsets, near=1.6)[0] == pytest.approx(alone)
    assert lane_period(offsets, near=12.0)[0] == pytest.approx(alone)


def _brno_still_as_the_cli_sees_it(session: str):
    """``topview camera screen.png`` on a BrnoCompSpeed view (its detected road users, no mask): the calibration
    and its mean relative error on the view's surveyed distance pairs."""
    import json

    import cv2

    from topview.camera.select import calibrate_clip
    from topview.detect.still import road_users_in_still
    from topview.io.manifest import load_manifest

    folder = DATA / "brnocompspeed" / "dataset" / session
    pairs = json.loads((folder / "gt_data.json").read_text())["distanceMeasurement"]
    p1, p2 = (np.array([np.asarray(p[k], float)[:2] / p[k][2] for p in pairs]) for k in ("p1", "p2"))
    true = np.array([p["distance"] for p in pairs])
    frame = cv2.imread(str(folder / "screen.png"))
    cal, _ = calibrate_clip(frame, road_users_in_still(frame, load_manifest(ROOT / "data_manifest.yaml")), None,
                            mode="metric")
    measured = np.linalg.norm(cal.to_ground(p1) - cal.to_ground(p2), axis=1)
    return cal, float(np.mean(np.abs(measured - true) / true))


@needs_data
@needs_models
def test_a_brnocompspeed_still_without_its_mask_takes_the_lane_width_its_vehicles_agree_with():
    """session0_left as ``topview camera STILL`` sees it (its detected vehicles, no mask): its lane markings
    score a half lane best (13.0 m of camera height beside the vehicles' 8.5 m), which put the surveyed pairs
    23% off; the lane width that agrees with the vehicles brings them within 10% (measured 7.3%)."""
    cal, error = _brno_still_as_the_cli_sees_it("session0_left")
    heights = cal.evidence["height_estimates_m"]
    assert len(heights) == 2 and max(heights) / min(heights) < 1.35, cal.evidence["scale_source"]
    assert error < 0.10


def test_a_scale_from_lane_markings_alone_is_warned_of_where_its_gaps_do_not_all_fit():
    """Four 3.5 m lanes seen from 8 m, and the same with a kerb's edge 1.2 m beyond the last line: the lanes alone
    explain every gap and are not warned of; with the kerb one gap is left unexplained, and with nothing else to
    check it the warning names it. Beside a road user's size (which checks it) no warning."""
    from topview.camera.calibrate import calibrate_metric, scale_warnings

    vp = CAM.vanishing_point([0.0, 1.0, 0.0])
    lanes = np.array([-7.0, -3.5, 0.0, 3.5, 7.0]) / 8

    def warned(offsets, **given):
        cal = calibrate_metric(vp, CAM.horizon(), 352, 288, focal_px=CAM.focal_px, lane_offsets_unit=offsets,
                               **given)
        return [w for w in scale_warnings(cal.evidence) if "lane markings alone" in w]

    assert warned(lanes) == []
    kerb = np.append(lanes, 8.2 / 8)
    assert len(warned(kerb)) == 1 and "explains 4 of the 5 gaps" in warned(kerb)[0]
    assert "--to-ground" in warned(kerb)[0]
    person = CAM.project(np.array([[0.3, 12.0, 0.0], [0.3, 12.0, 1.7]]))[0]
    tracks = pd.DataFrame({"frame": [0], "track_id": [0], "class": ["person"], "x1": [person[0, 0] - 4],
                           "x2": [person[0, 0] + 4], "y1": [person[1, 1]], "y2": [person[0, 1]]})
    assert warned(kerb, tracks=tracks) == []


def test_one_gap_between_markings_that_disagrees_with_the_road_users_is_not_taken():
    """Three markings 1.6 m and 5.2 m apart seen from 8 m, and a person (whose box, a little loose, reads 9.8 m):
    no lane width explains two gaps, so the best "lane" is the one 5.2 m gap (a camera 5.4 m high), 1.8x off the
    person; a lone gap is no repeated width and could be a lane, two or a shoulder, so it is not taken and the
    person alone sets the height (before, the two averaged to 6.0 m). A lone gap of 3.5 m, which agrees with the
    person within 1.35x, is taken."""
    from topview.camera.calibrate import calibrate_metric

    vp = CAM.vanishing_point([0.0, 1.0, 0.0])
    person = CAM.project(np.array([[0.3, 12.0, 0.0], [0.3, 12.0, 1.7]]))[0]
    tracks = pd.DataFrame({"frame": [0], "track_id": [0], "class": ["person"], "x1": [person[0, 0] - 4],
                           "x2": [person[0, 0] + 4], "y1": [person[1, 1]], "y2": [person[0, 1]]})

    def calibrated(ground_offsets_m):
        return calibrate_metric(vp, CAM.horizon(), 352, 288, focal_px=CAM.focal_px, tracks=tracks,
                                lane_offsets_unit=np.array(ground_offsets_m) / CAM.height_m)

    alone = calibrate_metric(vp, CAM.horizon(), 352, 288, focal_px=CAM.focal_px, tracks=tracks).camera.height_m
    lone = calibrated([0.0, 1.6, 6.8])
    assert lone.camera.height_m == pytest.approx(alone), lone.evidence["scale_source"]
    assert "not taken" in lone.evidence["scale_source"] and len(lone.evidence["height_estimates_m"]) == 1
    agreeing = calibrated([0.0, 3.5])
    assert len(agreeing.evidence["height_estimates_m"]) == 2, agreeing.evidence["scale_source"]
    assert 8.0 < agreeing.camera.height_m < alone


@needs_data
@needs_models
def test_a_brnocompspeed_still_scaled_by_a_half_lane_is_warned_of(capsys):
    """session1_right through ``topview camera STILL --json`` (no road user in view, no mask): its lane markings
    include the guard rails' and the verge's edges, a lane width explains 3 of its 6 gaps, and the half lane it
    reads put the surveyed pairs 46.6% off, with 7% stated. Nothing else in view can check it: the JSON's
    warnings say so (and the log)."""
    import json

    from topview.cli import main

    still = DATA / "brnocompspeed" / "dataset" / "session1_right" / "screen.png"
    assert main(["camera", str(still), "--json", "--manifest", str(ROOT / "data_manifest.yaml")]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["scale_source"].startswith("lane width")
    assert [w for w in out["warnings"] if "lane markings alone" in w], out["warnings"]


@needs_data
@needs_models
def test_a_few_agreeing_cars_do_not_outvote_a_stills_lane_markings():
    """session2_left: its three detected cars agree on 9.35 m of camera height within 2%, but Czech cars are
    smaller than the 4.5 x 1.8 x 1.5 m prior (0.89 x its size under the truth-fitted cameras). With their spread
    as their error they outweighed the lane markings' 7.0 m seven to one, and the surveyed pairs were 14.7% off;
    with the fleet's own uncertainty (8%) the two are averaged, and the pairs come within 5% (measured 2.4%)."""
    from topview.camera.calibrate import PRIOR_BIAS

    cal, error = _brno_still_as_the_cli_sees_it("session2_left")
    assert "3 vehicles" in cal.evidence["scale_source"] and "lane width" in cal.evidence["scale_source"]
    cars, lanes = cal.evidence["height_estimates_m"]
    assert cal.evidence["height_errors_m"][0] == pytest.approx(PRIOR_BIAS["vehicles"] * cars)
    assert min(cars, lanes) < cal.camera.height_m < max(cars, lanes)
    assert error < 0.05


def test_lane_period_gives_up_on_one_marking():
    from topview.camera.calibrate import lane_period

    assert lane_period(np.array([2.0])) == (None, 0)


def test_a_cameras_own_lane_width_sets_the_scale_of_its_lane_markings():
    """Four 3.75 m lanes seen from 8 m: the unit-height camera sees its markings 3.75 / 8 apart. With the road's
    lane width given the height comes out right; with the 3.5 m default it is 7% short, as it says."""
    vp = CAM.vanishing_point([0.0, 1.0, 0.0])
    offsets = (np.arange(5) - 2) * 3.75 / CAM.height_m
    given = calibrate_metric(vp, CAM.horizon(), 352, 288, focal_px=CAM.focal_px, lane_offsets_unit=offsets,
                             lane_width_m=3.75)
    default = calibrate_metric(vp, CAM.horizon(), 352, 288, focal_px=CAM.focal_px, lane_offsets_unit=offsets)
    assert given.camera.height_m == pytest.approx(8.0, rel=1e-6)
    assert default.camera.height_m == pytest.approx(8.0 * 3.5 / 3.75, rel=1e-6)
    assert "lane width 3.75 m" in given.evidence["scale_source"]
    assert "lane width 3.5 m" in default.evidence["scale_source"]


@needs_data
def test_the_manifests_lane_width_reaches_a_stills_calibration():
    """calibrate_clip passes a camera's ``calibration.lane_width_m`` on: on a BrnoCompSpeed frame with no road
    users the lane markings alone set the height, which then scales with the lane width."""
    import cv2

    from topview.camera.select import calibrate_clip
    from topview.io.manifest import CalibrationOverride

    frame = cv2.imread(str(DATA / "brnocompspeed" / "dataset" / "session1_center" / "screen.png"))
    none = pd.DataFrame(columns=["frame", "track_id", "class", "x1", "y1", "x2", "y2"])
    default, _ = calibrate_clip(frame, none, None)
    wide, _ = calibrate_clip(frame, none, CalibrationOverride(lane_width_m=4.0))
    assert "lane width 3.5 m" in default.evidence["scale_source"]
    assert wide.camera.height_m == pytest.approx(default.camera.height_m * 4.0 / 3.5, rel=1e-6)


def test_camera_cli_refuses_a_lane_width_in_the_wrong_unit(capsys, tmp_path):
    from topview.cli import main

    assert main(["camera", str(tmp_path / "frame.png"), "--lane-width", "12", "--json"]) == 2
    assert "--lane-width 12: a lane is 2-5 m wide" in capsys.readouterr().err


def test_height_from_crossing_and_queued_traffic():
    """Cars crossing the road at a junction (boxed across it, not along it) and cars queued behind a nearer
    car (their visible boxes are cut, so they look farther) must not bias the camera height."""
    road = np.radians(12.0)
    rows = []
    for t in range(8):  # 8 crossing cars, one per frame range, each driving 6 m across the road
        for f in range(10):
            xy = np.array([[-8.0 + 0.6 * f, 14.0 + 4 * t]]) @ np.array([[np.cos(road), -np.sin(road)],
                                                                       [np.sin(road), np.cos(road)]])
            px = project_corners(CAM.P, box_corners_world(xy, np.array([road + np.pi / 2]),
                                                          np.array([CLASS_SIZE_M["car"]])))[0]
            rows.append((100 * t + f, t, "car", *px.min(0), *px.max(0)))
    for q in range(6):  # queues of 4: each car behind is hidden up to the roof by the one in front
        xy = np.column_stack([np.full(4, 1.5), 12.0 + 6 * q + 5.0 * np.arange(4)])
        px = project_corners(CAM.P, box_corners_world(xy, np.full(4, road), np.array([CLASS_SIZE_M["car"]] * 4)))
        boxes = np.column_stack([px.min(1), px.max(1)])
        boxes[1:, 3] = np.minimum(boxes[1:, 3], boxes[:-1, 1] + 0.2 * (boxes[:-1, 3] - boxes[:-1, 1]))
        rows += [(5000 + q, 50 + 4 * q + i, "car", *b) for i, b in enumerate(boxes)]
    tracks = pd.DataFrame(rows, columns=["frame", "track_id", "class", "x1", "y1", "x2", "y2"])
    cal = calibrate_metric(CAM.vanishing_point([np.sin(road), np.cos(road), 0]), CAM.horizon(), 352, 288, tracks,
                           vp2=CAM.vanishing_point([np.cos(road), -np.sin(road), 0]))
    assert cal.camera.height_m == pytest.approx(8.0, rel=0.02), cal.evidence


def test_unoccluded_drops_only_boxes_behind_a_nearer_one():
    from topview.camera.calibrate import unoccluded

    t = pd.DataFrame({"frame": [0, 0, 0, 1], "x1": [10, 20, 200, 20], "y1": [50, 40, 50, 40],
                      "x2": [60, 70, 250, 70], "y2": [100, 80, 100, 80]})
    # box 1 overlaps box 0, which reaches lower (nearer): hidden; box 2 is apart; box 3 is alone in its frame
    assert unoccluded(t).tolist() == [True, False, True, True]


@needs_data
@needs_models
def test_camera_cli_on_a_real_still_measures_the_surveyed_distances(capsys):
    """`topview camera STILL --to-ground` on BrnoCompSpeed session0_center's frame: the scale from its lane
    markings and the vehicles in it; the surveyed pairs of gt_data.json (used only to check) within 15%
    (measured: 8% mean on this view, 13% over sessions 0-3; see pipelines/evaluate_geometry.py)."""
    import json

    from topview.cli import main

    session = DATA / "brnocompspeed" / "dataset" / "session0_center"
    pairs = json.loads((session / "gt_data.json").read_text())["distanceMeasurement"]
    pts = [[p[k][0] / p[k][2], p[k][1] / p[k][2]] for p in pairs for k in ("p1", "p2")]
    assert main(["camera", str(session / "screen.png"), "--json", "--manifest", str(ROOT / "data_manifest.yaml"),
                 "--to-ground", *[f"{x},{y}" for x, y in pts]]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["mode"] == "metric" and "lane width" in out["scale_source"] and "vehicle" in out["scale_source"]
    assert not [w for w in out["warnings"] if "lane markings alone" in w]  # its vehicles check the lanes
    ground = np.array(out["ground"], float).reshape(-1, 2, 2)
    err = np.abs(np.linalg.norm(ground[:, 0] - ground[:, 1], axis=1) / [p["distance"] for p in pairs] - 1)
    assert err.mean() < 0.15, err
    scale = out["scale_m_per_px"]  # centimetres a pixel near the camera, coarser up the view
    assert 0.005 < scale["bottom_centre"] < scale["centre"] < 1.0


def test_camera_height_weights_each_class_by_how_well_its_road_users_agree():
    """Twelve people of the prior's size agree on the height; five vehicles of mixed sizes (0.8-1.3 x a car, as
    a detector's "cars" are: minis to vans) do not, and their median is off. Weighted by its precision each class
    counts as much as its road users agree, so the people nearly set the height (the vehicles keep the weight of
    the 2% prior-bias floor the people's error is held to); the plain median of the two was off by twice as much."""
    from topview.camera.calibrate import combine_heights

    road = np.radians(12.0)
    people = np.column_stack([np.linspace(-6, 6, 12), np.linspace(12, 40, 12)])
    cars = np.array([[-2.0, 15.0], [2.0, 21.0], [-2.0, 27.0], [2.0, 33.0], [-2.0, 39.0]])
    xy = np.vstack([people, cars])
    scale = np.array([0.8, 1.05, 1.15, 1.2, 1.3])
    size = np.vstack([np.tile(CLASS_SIZE_M["person"], (12, 1)), np.outer(scale, CLASS_SIZE_M["car"])])
    px = project_corners(CAM.P, box_corners_world(xy, np.full(len(xy), road), size))
    n = len(xy)
    tracks = pd.DataFrame({"frame": np.arange(n), "track_id": np.arange(n), "class": ["person"] * 12 + ["car"] * 5,
                           "x1": px.min(1)[:, 0], "y1": px.min(1)[:, 1], "x2": px.max(1)[:, 0],
                           "y2": px.max(1)[:, 1]})
    vp = CAM.vanishing_point([np.sin(road), np.cos(road), 0])
    cal = calibrate_metric(vp, CAM.horizon(), 352, 288, tracks, focal_px=CAM.focal_px)
    people_h, vehicles_h = cal.evidence["height_estimates_m"]
    assert people_h == pytest.approx(8.0, rel=1e-3) and abs(vehicles_h / 8.0 - 1) > 0.08, cal.evidence
    plain = abs(np.median([people_h, vehicles_h]) / 8.0 - 1)  # what the plain median of the two gave
    assert plain > 0.05
    assert abs(cal.camera.height_m / 8.0 - 1) < min(0.03, plain / 2), cal.evidence
    assert combine_heights([10.0, 7.0], [0.1, 1.0]) == pytest.approx(10.0 - 3.0 / 101, rel=1e-9)
    # the stated scale error: the people's 3% floor and the vehicles' spread, widened where the two disagree
    # by more than those errors allow
    stated = cal.evidence["scale_rel_error"]
    e = np.array(cal.evidence["height_errors_m"]) / cal.evidence["height_estimates_m"]
    assert stated >= 1 / np.sqrt((1 / e ** 2).sum()) - 1e-12
    assert abs(cal.camera.height_m / 8.0 - 1) < 2 * stated


def test_the_stated_scale_error_widens_when_the_evidence_disagrees():
    """Estimates that agree within their errors keep their combined precision (one alone: its own relative
    error); estimates farther apart than their errors allow widen it by the Birge ratio, sqrt(chi^2 / (n - 1)),
    so the error stated for a camera whose people and vehicles disagree by a third covers the gap."""
    from topview.camera.calibrate import combine_heights, scale_rel_error

    assert scale_rel_error([8.0], [0.4], 8.0) == pytest.approx(0.05)
    agree = scale_rel_error([8.0, 8.1], [0.4, 0.405], 8.05)
    assert agree == pytest.approx(0.05 / np.sqrt(2), rel=1e-3)
    est, err = [6.0, 8.0], [0.3, 0.4]  # both 5%, a third apart
    h = combine_heights(est, err)
    wide = scale_rel_error(est, err, h)
    assert wide > 3 * 0.05 / np.sqrt(2)
    assert np.abs(np.log(np.array(est) / h)).max() < 1.5 * wide  # either estimate within 1.5 stated errors


def _people_grid(camera) -> pd.DataFrame:
    """Twenty people of the prior's size on a 12 x 28 m grid ahead of ``camera``, one box each."""
    xs, ys = np.meshgrid(np.linspace(-6, 6, 4), np.linspace(12, 40, 5))
    xy = np.column_stack([xs.ravel(), ys.ravel()])
    px = project_corners(camera.P, box_corners_world(xy, np.zeros(len(xy)), np.tile(CLASS_SIZE_M["person"],
                                                                                      (len(xy), 1))))
    return pd.DataFrame({"frame": np.arange(len(xy)), "track_id": np.arange(len(xy)), "class": "person",
                         "x1": px.min(1)[:, 0], "y1": px.min(1)[:, 1], "x2": px.max(1)[:, 0], "y2": px.max(1)[:, 1]})


@pytest.mark.parametrize("focal_factor", [1.15, 0.87])
def test_a_wrong_focal_length_stretches_distances_along_the_road_not_across_it(focal_factor):
    """What the stated along- and across-road errors rest on: with the true VP and horizon but a focal length
    15% off, people's heights still give the camera height (within 1%), so 10 m across the road stays within 2%,
    while 20 m along it comes out 0.8-0.85 x as far off (in log) as the focal length: first order, as stated."""
    vp = CAM.vanishing_point([0.0, 1.0, 0.0])
    cal = calibrate_metric(vp, CAM.horizon(), 352, 288, _people_grid(CAM), focal_px=CAM.focal_px * focal_factor)
    assert cal.camera.height_m == pytest.approx(8.0, rel=0.01)

    def measured(a, b):
        img, _ = CAM.project(np.array([[*a, 0.0], [*b, 0.0]]))
        g = cal.to_ground(img)
        return float(np.linalg.norm(g[0] - g[1]))

    across = measured((-5.0, 25.0), (5.0, 25.0)) / 10
    along = measured((0.0, 15.0), (0.0, 35.0)) / 20
    assert across == pytest.approx(1.0, abs=0.02)
    assert 0.75 <= np.log(along) / np.log(focal_factor) <= 1.0, along


def test_the_stated_focal_and_distance_errors_follow_where_the_focal_length_came_from():
    """Given: no error; the field-of-view prior: its own; from the zenith: an unseen 1% road grade, amplified as
    the camera looks flatter, widened by the spread over resampled copies. Lateral evidence leaves the focal
    length's error to the along-road distances; broken lines (a length along the road) move it across."""
    from topview.camera.calibrate import FOCAL_PRIOR_ERROR, ROAD_GRADE, distance_rel_errors, focal_rel_error

    assert focal_rel_error("given", 15.0, 0.0) == 0.0
    assert focal_rel_error("60 deg field-of-view prior", 15.0, 0.0, 3.0) == FOCAL_PRIOR_ERROR
    flat, steep = (focal_rel_error("road VP and vertical VP", t, 0.0) for t in (7.0, 30.0))
    assert flat == pytest.approx(ROAD_GRADE / np.sin(np.radians(14.0)), rel=1e-9) and flat > 3 * steep
    assert focal_rel_error("road VP and vertical VP", 30.0, 0.0, 4.0) == pytest.approx(
        np.hypot(steep, np.log(4.0) / 2))
    assert focal_rel_error("two vanishing points", 30.0, 0.0, 1.21) == pytest.approx(np.log(1.1))
    lateral = distance_rel_errors(0.05, 0.12)
    assert lateral["across_road_rel_error"] == 0.05 and lateral["along_road_rel_error"] == pytest.approx(0.13)
    dashes = distance_rel_errors(0.05, 0.12, along_road_share=1.0)
    assert dashes["along_road_rel_error"] == 0.05 and dashes["across_road_rel_error"] == pytest.approx(0.13)
    assert distance_rel_errors(None, 0.1) == {"along_road_rel_error": None, "across_road_rel_error": None}
    # a calibration states them: the synthetic camera's people set its scale, the zenith-less focal is given
    cal = calibrate_metric(CAM.vanishing_point([0.0, 1.0, 0.0]), CAM.horizon(), 352, 288, _people_grid(CAM),
                           focal_px=CAM.focal_px)
    assert cal.evidence["focal_rel_error"] == 0.0
    assert cal.as_json()["along_road_rel_error"] == cal.as_json()["scale_rel_error"] > 0


@needs_data
@needs_models
def test_a_stills_stated_along_road_error_covers_the_truth_where_its_scale_error_alone_does_not(monkeypatch):
    """BrnoCompSpeed session3_right as ``topview camera STILL`` sees it: nothing in view measures its focal
    length, so it takes the field-of-view prior. Under the default 45-deg prior (0.85x the truth-fitted focal
    length) its stated errors cover the truth along and across the road. Under a 60-deg prior (0.61x) its
    distances along the road come out 26% short (log 0.30): its size evidence alone states 13.7%, which that
    misses by over two errors; with the prior's error added, the along-road error it states covers it, and across
    the road its stated error covers the scale that fits the truth there."""
    import json

    import topview.camera.calibrate as calibrate

    pairs = json.loads((DATA / "brnocompspeed" / "dataset" / "session3_right" / "gt_data.json").read_text())[
        "distanceMeasurement"]
    p1, p2 = (np.array([np.asarray(p[k], float)[:2] / p[k][2] for p in pairs]) for k in ("p1", "p2"))
    true = np.array([p["distance"] for p in pairs])
    along = np.array([bool(p["toVP1"]) for p in pairs])

    def off(cal):
        measured = np.linalg.norm(cal.to_ground(p1) - cal.to_ground(p2), axis=1)
        return [abs(np.log(np.median(true[m] / measured[m]))) for m in (along, ~along)]

    cal, _ = _brno_still_as_the_cli_sees_it("session3_right")
    ev = cal.evidence
    assert "45 deg field-of-view prior" == ev["focal_source"]
    off_along, off_across = off(cal)
    assert off_along < ev["along_road_rel_error"] and off_across < ev["across_road_rel_error"] * 1.2
    monkeypatch.setattr(calibrate, "DEFAULT_HFOV_DEG", 60.0)
    cal, _ = _brno_still_as_the_cli_sees_it("session3_right")
    ev = cal.evidence
    assert "60 deg field-of-view prior" == ev["focal_source"]
    off_along, off_across = off(cal)
    assert off_along > 2 * ev["scale_rel_error"]
    assert off_along < ev["along_road_rel_error"] * 1.2
    assert off_across < ev["across_road_rel_error"] * 1.2


def test_a_fleets_own_car_size_sets_the_scale_the_default_gets_wrong():
    """Five cars of KITTI's mean size (3.88 x 1.63 x 1.53 m, Karlsruhe's fleet) seen by an 8 m camera: under the
    default car (4.5 x 1.8 x 1.5) they look farther away than they are and the height comes out over 5% high;
    given the fleet's size (the manifest's geometry.class_sizes_m) it is exact, and each observation's 3D box
    carries that size."""
    kitti = (3.88, 1.63, 1.53)
    road = np.radians(12.0)
    xy = np.array([[-2.0, 15.0], [2.0, 21.0], [-2.0, 27.0], [2.0, 33.0], [-2.0, 39.0]])
    px = project_corners(CAM.P, box_corners_world(xy, np.full(5, road), np.tile(kitti, (5, 1))))
    tracks = pd.DataFrame({"frame": 0, "track_id": np.arange(5), "class": "car", "x1": px.min(1)[:, 0],
                           "y1": px.min(1)[:, 1], "x2": px.max(1)[:, 0], "y2": px.max(1)[:, 1]})
    vp = CAM.vanishing_point([np.sin(road), np.cos(road), 0])
    default = calibrate_metric(vp, CAM.horizon(), 352, 288, tracks, focal_px=CAM.focal_px)
    local = calibrate_metric(vp, CAM.horizon(), 352, 288, tracks, focal_px=CAM.focal_px,
                             class_sizes={"car": kitti})
    assert default.camera.height_m / 8.0 - 1 > 0.05, default.evidence
    assert local.camera.height_m == pytest.approx(8.0, rel=1e-3), local.evidence
    obs = build_observations(tracks.assign(t_s=0.0), local, 25.0, float(vp[0]), class_sizes={"car": kitti})
    np.testing.assert_allclose(obs[["length_m", "width_m", "height_m"]].to_numpy(), np.tile(kitti, (5, 1)))
    np.testing.assert_allclose(obs[["x_m", "y_m"]].to_numpy(), xy - [CAM.x_m, 0], atol=0.05)


def test_one_person_and_one_car_in_a_still_set_the_scale():
    """A still with one person and one car (BrnoCompSpeed's and ETH's frames show one or two): each sets the
    height with the error of a single road user (10% and 12%), instead of the 8 m default height."""
    from topview.camera.calibrate import ONE_ROAD_USER_ERROR

    cam = PinholeCamera(352, 288, 320.0, 11.0, 15.0, 0.0, 1.0)  # 11 m: not the default height
    road = np.radians(12.0)
    xy = np.array([[-4.0, 18.0], [2.0, 21.0]])
    size = np.array([CLASS_SIZE_M["person"], CLASS_SIZE_M["car"]])
    px = project_corners(cam.P, box_corners_world(xy, np.full(2, road), size))
    tracks = pd.DataFrame({"frame": 0, "track_id": [0, 1], "class": ["person", "car"], "x1": px.min(1)[:, 0],
                           "y1": px.min(1)[:, 1], "x2": px.max(1)[:, 0], "y2": px.max(1)[:, 1]})
    vp = cam.vanishing_point([np.sin(road), np.cos(road), 0])
    cal = calibrate_metric(vp, cam.horizon(), 352, 288, tracks, focal_px=cam.focal_px)
    assert cal.camera.height_m == pytest.approx(11.0, rel=0.01), cal.evidence
    assert "1 people" in cal.evidence["scale_source"] and "1 vehicles" in cal.evidence["scale_source"]
    errors = np.array(cal.evidence["height_errors_m"]) / cal.evidence["height_estimates_m"]
    np.testing.assert_allclose(errors, [ONE_ROAD_USER_ERROR["people"], ONE_ROAD_USER_ERROR["vehicles"]])
    # with no road user and no lanes, the default height, and a confidence that says so
    empty = calibrate_metric(vp, cam.horizon(), 352, 288, tracks.iloc[:0], focal_px=cam.focal_px)
    assert empty.camera.height_m == 8.0 and empty.confidence < 0.1 and "default" in empty.evidence["scale_source"]


def test_a_box_fit_that_reaches_the_camera_plane_does_not_break_the_batch():
    """Seen on synthetic seed 509: one car's box, started at the unit-height camera's scale, passes through the
    camera's plane; its normal equations reach 1e23 and numpy called the batch singular, losing every box's fit.
    That box is left to the rms check and its neighbour in the batch is still fitted exactly. Started at its own
    size (the default since 2026-12-25), the same box converges, and so does its neighbour."""
    P = np.array([[396.02593050408149, 172.90334843106788, -32.901608103662298, 32.901608103662298],
                  [1.4435077007907835, 64.016861152360178, -416.50255595833141, 416.50255595833141],
                  [0.0, 0.98080616862035397, -0.19498528046050501, 0.19498528046050501]])
    bad = np.array([176.38325163447706, 174.2196885978687, 247.72409279159172, 252.3301944016477])
    size = np.array([CLASS_SIZE_M["car"]] * 2)
    heading = np.array([0.28809310315044856, 0.288])
    good_xy = np.array([[0.5, 3.0]])
    px = project_corners(P, box_corners_world(good_xy, heading[1:], size[1:] * 0.1))[0]  # a car seen from 10 m
    boxes = np.vstack([bad, np.r_[px.min(0), px.max(0)]])
    start = np.array([[0.19880047988936195, 2.003534919254458], [0.45, 2.9]])
    xy, k, rms = fit_boxes(P, boxes, heading, size, start, fit_scale=True, start_scale=np.ones(2))
    assert k[1] == pytest.approx(0.1, rel=1e-3) and rms[1] < 0.01
    assert not rms[0] < 0.15 * (bad[3] - bad[1])  # the diverged box does not pass as a fit
    xy, k, rms = fit_boxes(P, boxes, heading, size, start, fit_scale=True)
    assert k[1] == pytest.approx(0.1, rel=1e-3) and rms[1] < 0.01
    assert rms[0] < 0.02 * (bad[3] - bad[1]) and 0.025 < k[0] < 20  # within a pixel or two, inside the bounds


def test_a_second_vp_far_outside_the_image_does_not_set_the_focal_length():
    """A cross-road VP 27 image widths away (BrnoCompSpeed session3_right) is a direction, not a position: it is
    not used for f^2 = -(v1 - c).(v2 - c); a nearer orthogonal VP is."""
    from topview.camera.calibrate import focal_from_vps
    from topview.camera.calibrate import pick_vp2
    from topview.vp.types import SceneGeometry

    road = np.radians(20.0)
    vp = CAM.vanishing_point([np.sin(road), np.cos(road), 0])
    cross = CAM.vanishing_point([np.cos(road), -np.sin(road), 0])
    far = vp + 12 * (cross - vp)  # on the horizon, 30 widths out: its lines would be nearly parallel
    centre = np.array([176.0, 144.0])
    assert np.hypot(*(far - centre)) > 20 * 352 and np.hypot(*(cross - centre)) < 4 * 352
    assert focal_from_vps(vp, far, 352, 288) is not None  # a plausible focal length, so only the rule drops it
    geometry = SceneGeometry(vp, CAM.horizon(), "lines", 1.0, {"vps": [vp.tolist(), far.tolist(), cross.tolist()]})
    np.testing.assert_allclose(pick_vp2(geometry, 352, 288), cross)
    geometry.extra["vps"] = [vp.tolist(), far.tolist()]
    assert pick_vp2(geometry, 352, 288) is None


@needs_data
@needs_models
def test_stationary_flag_agrees_with_the_annotators_on_real_footage(tmp_path):
    """JamCam 03601 through the whole pipeline: our stationary flag (ground speed < 0.5 m/s) against the
    annotators' stopped flags on the matched boxes. Measured F1 0.70 and accuracy 0.967 against 0.935 for
    always saying "moving" (0.56 and 0.936 while boxes cut by the frame's edge read as stationary)."""
    from topview.cli import main
    from topview.evaluation.stationary import flag_agreement, match_boxes, read_cvat_attributes

    assert main(["run", str(CLIP_03601), "--out", str(tmp_path), "--no-rerun", "-q"]) == 0
    ours = pd.read_parquet(next(tmp_path.glob("*/*/tracks.parquet")))
    truth = read_cvat_attributes(GT_03601.with_name(GT_03601.stem + "_attrs.csv"))
    a = flag_agreement(*match_boxes(ours, truth)[["stopped", "stationary"]].T.to_numpy())
    assert a["pairs"] > 1500
    assert a["f1"] > 0.62 and a["accuracy"] > a["majority_accuracy"] + 0.02, a


def test_detector_like_boxes_keep_a_cut_side_on_the_frame_edge():
    """The synthetic evaluation's boxes: a side the frame cuts stays on the edge (as YOLOX's do on JamCam, 0-2 px),
    not jittered into the frame; whole boxes are jittered and everything lies inside the frame."""
    detector_like_boxes = pipeline_module("evaluate_geometry").detector_like_boxes
    n = 400
    whole = np.tile([100.0, 100.0, 140.0, 130.0], (n, 1))
    cut = np.tile([200.0, 240.0, 300.0, 288.0], (n, 1))  # its full extent reaches y = 330, past the bottom
    boxes = np.vstack([whole, cut])
    amodal = np.vstack([whole, np.tile([200.0, 240.0, 300.0, 330.0], (n, 1))])
    objects = pd.DataFrame(np.hstack([boxes, amodal]), columns=["x1", "y1", "x2", "y2", "amodal_x1", "amodal_y1",
                                                               "amodal_x2", "amodal_y2"])
    out = detector_like_boxes(objects, 352, 288, np.random.default_rng(0))
    assert (out >= 0).all() and (out[:, [0, 2]] <= 352).all() and (out[:, [1, 3]] <= 288).all()
    assert (out[n:, 3] == 288).mean() > 0.99  # 42 px past the edge, jitter sd 1 px: always clipped to it
    assert 0.3 < np.std(out[:n, 3]) < 1.0 and 1.5 < np.std(out[n:, 0]) < 2.5  # 2% of 30 px and 100 px


def test_one_frame_edge_test_for_every_stage():
    """The VP's trajectory lines, the camera's size votes, the canvas and the 3D fit share :func:`cut_sides`: a side
    at 2 px or nearer to an edge is cut, at 2.5 px it is not, each side on its own; tables and arrays agree."""
    from topview.frame_edge import cut_sides, whole_boxes

    boxes = np.array([[2.0, 50, 100, 100],  # left cut (at the tolerance)
                      [2.5, 50, 100, 100],  # whole (just inside it)
                      [50, 0, 100, 100],  # top cut
                      [50, 50, 350, 100],  # right cut (352 - 2)
                      [50, 50, 100, 285.5],  # whole
                      [0, 0, 352, 288]])  # every side cut
    expected = np.array([[1, 0, 0, 0], [0, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 0], [1, 1, 1, 1]], bool)
    np.testing.assert_array_equal(cut_sides(boxes, 352, 288), expected)
    table = pd.DataFrame(boxes, columns=["x1", "y1", "x2", "y2"]).assign(track_id=range(6))
    np.testing.assert_array_equal(cut_sides(table, 352, 288), expected)
    assert whole_boxes(table, 352, 288)["track_id"].tolist() == [1, 4]
    assert cut_sides(np.zeros((0, 4)), 352, 288).shape == (0, 4)


@needs_data
def test_the_brno_projector_reproduces_the_published_calibrations_errors_that_the_issue_quotes():
    """Our re-implementation of the BrnoCompSpeed projector, on every distanceMeasurement pair of sessions 0-3:
    the published automatic calibration (Dubska BMVC14) measures 14.1% mean error and the one fitted to the ground
    truth 1.7% (the figures of the dataset's authors, quoted in issue 5). A projector off by a convention (the pixel
    centre, VP3's sign, the plane's distance) would not reach both."""
    import json

    ev = pipeline_module("evaluate_geometry")
    root = DATA / "brnocompspeed"
    published = json.loads((root / "results_camera_calibrations.json").read_text())
    errors = {"dubska_bmvc14": [], "dubska_optimal_calib": []}
    for session_dir in sorted((root / "dataset").glob("session[0-3]_*")):
        pairs = json.loads((session_dir / "gt_data.json").read_text())["distanceMeasurement"]
        p1 = np.array([np.asarray(p["p1"], float)[:2] / p["p1"][2] for p in pairs])
        p2 = np.array([np.asarray(p["p2"], float)[:2] / p["p2"][2] for p in pairs])
        true = np.array([p["distance"] for p in pairs])
        for name in errors:
            measured = ev.published_distances(published[session_dir.name][name], p1, p2)
            errors[name].append(ev.relative_errors(measured, true))
    assert sum(len(e) for e in errors["dubska_bmvc14"]) > 90
    assert np.concatenate(errors["dubska_bmvc14"]).mean() == pytest.approx(0.141, abs=0.01)
    assert np.concatenate(errors["dubska_optimal_calib"]).mean() == pytest.approx(0.017, abs=0.004)


def _survey_of(camera, ground_bev, rotation_deg: float, offset, mirror: float = 1.0):
    """Ground points of ``camera``'s BEV as a survey would give them: rotated, offset (national-grid sized) and
    optionally in a left-handed frame (y flipped)."""
    a = np.radians(rotation_deg)
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    return (ground_bev @ rot.T + offset) * [1.0, mirror]


@pytest.mark.parametrize("mirror", [1.0, -1.0])
def test_a_surveyed_cameras_pinhole_is_recovered_from_its_point_pairs(mirror):
    """Six surveyed points in national-grid metres (and in a left-handed frame) give back CAM's focal length,
    height, tilt and roll, and the calibration maps pixels to the survey's frame and back."""
    from topview.camera.survey import fit_survey

    ground = np.array([[-5, 10], [5, 10], [6, 40], [-6, 40], [0, 25.0], [3, 18]])
    px, _ = CAM.project(np.column_stack([ground, np.zeros(len(ground))]))
    survey = _survey_of(CAM, ground, 40.0, [531000.0, 181000.0], mirror)
    fit = fit_survey(px, survey, CAM.width, CAM.height)
    cam = fit.camera
    assert cam.focal_px == pytest.approx(CAM.focal_px, rel=1e-6) and cam.height_m == pytest.approx(CAM.height_m, rel=1e-6)
    assert cam.tilt_deg == pytest.approx(CAM.tilt_deg, abs=1e-6) and cam.roll_deg == pytest.approx(CAM.roll_deg, abs=1e-6)
    cal = Calibration(cam, "explicit", 1.0, {}, None, fit.frame)
    probe = np.array([[2.0, 15.0], [-3.0, 33.0]])
    probe_px, _ = CAM.project(np.column_stack([probe, np.zeros(2)]))
    np.testing.assert_allclose(cal.to_ground(probe_px), _survey_of(CAM, probe, 40.0, [531000.0, 181000.0], mirror),
                               atol=1e-4)
    np.testing.assert_allclose(cal.to_image(cal.to_ground(probe_px)), probe_px, atol=1e-6)
    # clicked a pixel off, the camera is still close
    noisy = fit_survey(px + np.random.default_rng(1).normal(0, 1.0, px.shape), survey, CAM.width, CAM.height)
    assert noisy.camera.focal_px == pytest.approx(CAM.focal_px, rel=0.05)
    assert noisy.camera.height_m == pytest.approx(CAM.height_m, rel=0.05)


def test_explicit_mode_fits_3d_boxes_and_gives_the_surveys_coordinates_and_keeps_the_homography_where_no_camera_fits():
    """Through calibrate_clip, a survey gives a metric camera: a car driving away is placed at its true ground
    point (the 3D box's, not the box bottom's) in the camera's BEV, heading along its view, and at the survey's
    coordinates of it. A survey no pinhole over flat ground can produce (one point 15 m off) falls back to the
    homography and says so."""
    from topview.camera.homography import HomographyCamera
    from topview.camera.select import calibrate_clip
    from topview.io.manifest import CalibrationOverride

    ground = np.array([[-5, 10], [5, 10], [6, 40], [-6, 40], [0, 25.0], [3, 18]])
    px, _ = CAM.project(np.column_stack([ground, np.zeros(len(ground))]))
    survey = _survey_of(CAM, ground, 90.0, [100.0, 200.0])  # the view looks along the survey's -x
    override = CalibrationOverride(mode="explicit", image_points=px.tolist(), ground_points=survey.tolist())
    frame = np.zeros((CAM.height, CAM.width, 3), np.uint8)
    xy = np.column_stack([np.full(50, -1.5), 15 + 10 * np.arange(50) / 25.0])
    tracks = _drive(xy)
    cal, _ = calibrate_clip(frame, tracks, override)
    assert isinstance(cal, Calibration) and cal.mode == "explicit"
    assert cal.as_json()["survey"]["reprojection_rms_px"] < 1e-3
    assert "map_pose" not in cal.evidence  # a local frame: the manifest's lat/lon and heading place it
    obs = build_observations(tracks, cal, 25.0, float(CAM.vanishing_point([0, 1, 0])[0]))
    np.testing.assert_allclose(obs[["x_m", "y_m"]].to_numpy(), xy, atol=0.05)
    np.testing.assert_allclose(obs[["survey_x_m", "survey_y_m"]].to_numpy(), _survey_of(CAM, xy, 90.0, [100.0, 200.0]),
                               atol=0.05)
    assert np.abs(obs["heading_deg"].iloc[15:35]).max() < 2  # along the view
    assert np.isfinite(np.stack(obs["corners_px"].to_numpy())).all()
    assert len(cal.as_json()["survey"]["reprojection_px"]) == 6
    bent = survey.copy()
    bent[2] += [15.0, 0.0]
    flat, _ = calibrate_clip(frame, tracks, override.model_copy(update={"ground_points": bent.tolist()}))
    assert isinstance(flat, HomographyCamera) and "no pinhole camera" in flat.evidence["camera_fit"]
    # the point to check is named, with how far the others' camera puts it
    assert f"without point 2 (pixel {np.round(px[2], 1).tolist()})" in flat.evidence["camera_fit"]
    assert "15.0 m from its surveyed ground point" in flat.evidence["camera_fit"]


def test_a_survey_point_a_few_metres_off_still_fits_and_stands_out_in_the_residuals():
    """Three metres of typo on one of six points still fits a camera within 1% of the diagonal; its residual is
    the largest, so the survey's record says which point to check."""
    from topview.camera.select import calibrate_clip
    from topview.io.manifest import CalibrationOverride

    ground = np.array([[-5, 10], [5, 10], [6, 40], [-6, 40], [0, 25.0], [3, 18]])
    px, _ = CAM.project(np.column_stack([ground, np.zeros(len(ground))]))
    off = ground.copy()
    off[4] += [0.0, 3.0]
    cal, _ = calibrate_clip(np.zeros((CAM.height, CAM.width, 3), np.uint8), _drive(ground[:3]),
                            CalibrationOverride(image_points=px.tolist(), ground_points=off.tolist()))
    residuals = cal.as_json()["survey"]["reprojection_px"]
    assert isinstance(cal, Calibration) and int(np.argmax(residuals)) == 4 and max(residuals) > 2 * sorted(residuals)[-2]


def _camera_entry(calibration: dict, **position):
    from topview.io.manifest import Camera

    return Camera.model_validate({"id": "00001.08853", "calibration": calibration, **position})


#: where the test's camera stands on the national grid, and its view's grid bearing
SURVEY_E, SURVEY_N, SURVEY_BEARING = 531000.0, 181000.0, 40.0


def _grid_survey(ground_bev):
    """BEV points of CAM as a national-grid survey has them: the camera at (SURVEY_E, SURVEY_N), looking at
    SURVEY_BEARING."""
    return np.column_stack(bev_to_bng(ground_bev[:, 0], ground_bev[:, 1], *_lonlat(SURVEY_E, SURVEY_N),
                                      SURVEY_BEARING))


def _lonlat(e, n):
    from topview.geo import bng_to_lonlat

    return tuple(float(v) for v in bng_to_lonlat(e, n))


@pytest.mark.parametrize("crs", ["EPSG:27700", "EPSG:4326"])
def test_a_survey_in_a_map_crs_places_the_camera_and_its_road_users_on_the_map_by_itself(crs):
    """Six points clicked on a map (national grid, or lon/lat from a web map) place a camera the manifest gives no
    lat/lon or heading for: the clip's road users land at their true eastings/northings (within 5 cm), the
    camera's position and view heading come from the survey, and the BEV stays the camera's own."""
    from topview.geo import bng_to_lonlat
    from topview.pipeline import geometry_stage

    ground = np.array([[-5, 10], [5, 10], [6, 40], [-6, 40], [0, 25.0], [3, 18]])
    px, _ = CAM.project(np.column_stack([ground, np.zeros(len(ground))]))
    survey = _grid_survey(ground)
    if crs == "EPSG:4326":
        survey = np.column_stack(bng_to_lonlat(survey[:, 0], survey[:, 1]))
    camera = _camera_entry({"image_points": px.tolist(), "ground_points": survey.tolist(), "ground_crs": crs})
    xy = np.column_stack([np.full(50, -1.5), 15 + 10 * np.arange(50) / 25.0])
    obs, record, warnings = geometry_stage(Path("unused.mp4"), _drive(xy), 25.0, camera,
                                           background=np.zeros((CAM.height, CAM.width, 3), np.uint8))
    np.testing.assert_allclose(obs[["x_m", "y_m"]].to_numpy(), xy, atol=0.05)
    np.testing.assert_allclose(obs[["easting", "northing"]].to_numpy(), _grid_survey(xy), atol=0.05)
    np.testing.assert_allclose([record["camera_lon"], record["camera_lat"]], _lonlat(SURVEY_E, SURVEY_N), atol=1e-7)
    assert record["heading_deg"] == pytest.approx(SURVEY_BEARING, abs=0.01)
    assert "survey" in record["heading_source"] and not [w for w in warnings if "map" in w]
    assert record["survey"]["crs"] == crs and record["survey"]["frame"] == "EPSG:27700"


def test_a_map_survey_that_disagrees_with_the_manifest_says_so_and_a_local_one_in_grid_numbers_is_told_its_crs():
    from topview.pipeline import geometry_stage

    ground = np.array([[-5, 10], [5, 10], [6, 40], [-6, 40], [0, 25.0], [3, 18]])
    px, _ = CAM.project(np.column_stack([ground, np.zeros(len(ground))]))
    survey = {"image_points": px.tolist(), "ground_points": _grid_survey(ground).tolist()}
    lon, lat = _lonlat(SURVEY_E + 400, SURVEY_N)  # the manifest's lat/lon 400 m east, its heading 90 deg off
    tracks, frame = _drive(np.array([[0.0, 20.0]] * 3)), np.zeros((CAM.height, CAM.width, 3), np.uint8)
    _, record, warnings = geometry_stage(Path("unused.mp4"), tracks, 25.0, _camera_entry(
        survey | {"ground_crs": "EPSG:27700"}, lon=lon, lat=lat, heading_deg=130.0), background=frame)
    assert any("400 m from its lat/lon" in w for w in warnings) and any("heading_deg 130" in w for w in warnings)
    assert record["camera_lon"] == pytest.approx(_lonlat(SURVEY_E, SURVEY_N)[0], abs=1e-7)  # the survey's
    _, record, warnings = geometry_stage(Path("unused.mp4"), tracks, 25.0, _camera_entry(survey, lon=lon, lat=lat),
                                         background=frame)
    assert any("look like map coordinates; set calibration.ground_crs" in w for w in warnings)


def test_a_map_survey_no_pinhole_fits_still_maps_its_homography():
    """A bent survey in a map CRS keeps the bare homography (box bottom centres), and its ground still goes to
    the right eastings/northings (the points that fit, within a few metres of a 15 m typo)."""
    from topview.camera.homography import HomographyCamera
    from topview.camera.select import calibrate_clip
    from topview.io.manifest import CalibrationOverride

    ground = np.array([[-5, 10], [5, 10], [6, 40], [-6, 40], [0, 25.0], [3, 18], [-2, 30]])
    px, _ = CAM.project(np.column_stack([ground, np.zeros(len(ground))]))
    bent = _grid_survey(ground)
    bent[2] += [15.0, 0.0]
    override = CalibrationOverride(image_points=px.tolist(), ground_points=bent.tolist(), ground_crs="EPSG:27700")
    flat, _ = calibrate_clip(np.zeros((CAM.height, CAM.width, 3), np.uint8), _drive(ground[:3]), override)
    assert isinstance(flat, HomographyCamera)
    g = flat.to_ground(px)
    e, n = bev_to_bng(g[:, 0], g[:, 1], *flat.evidence["map_pose"])
    assert np.median(np.hypot(e - bent[:, 0], n - bent[:, 1])) < 5.0
    assert np.abs(g).max() < 100  # the frame is about the survey's centre, not the grid's origin
    # its visible ground, which has no camera to be in front of, holds every surveyed pixel's ground
    from shapely import Polygon, contains_xy

    from topview.camera.visible import visible_ground_polygon

    ring = visible_ground_polygon(flat, CAM.width, CAM.height)
    area = Polygon(np.column_stack(bev_to_bng(ring[:, 0], ring[:, 1], *flat.evidence["map_pose"])))
    assert contains_xy(area.buffer(0.01), e, n).all()


def test_a_survey_clicked_on_another_frame_size_is_refused_with_the_reason():
    """Pixels clicked on a full-resolution still do not belong to a 352x288 clip: a clear error (the pipeline
    keeps the clip's tracks and reports it), not a camera fitted to the wrong pixels."""
    from topview.camera.select import calibrate_clip
    from topview.io.manifest import CalibrationOverride

    ground = np.array([[-5, 10], [5, 10], [6, 40], [-6, 40], [0, 25.0], [3, 18]])
    px, _ = CAM.project(np.column_stack([ground, np.zeros(len(ground))]))
    override = CalibrationOverride(image_points=(px * 1920 / CAM.width).tolist(), ground_points=ground.tolist())
    with pytest.raises(ValueError, match=r"of the survey's 6 image_points lie outside this 352x288 frame"):
        calibrate_clip(np.zeros((CAM.height, CAM.width, 3), np.uint8), _drive(ground[:3]), override)


@pytest.mark.parametrize("calibration, message", [
    ({"image_points": [[0, 0], [1, 0], [1, 1], [0, 1]], "ground_points": [[0, 0], [1, 0], [1, 1], [0, 1]],
      "ground_crs": "EPSG:2272"}, "US survey foot, not metres"),
    ({"image_points": [[0, 0], [1, 0], [1, 1], [0, 1]], "ground_points": [[0, 0], [1, 0], [1, 1], [0, 1]],
      "ground_crs": "EPSG:99999999"}, "unknown CRS"),
    ({"ground_crs": "EPSG:27700"}, "give them"),
    ({"image_points": [[0, 0], [1, 0], [1, 1], [0, 1]],  # lat, lon clicked where EPSG:4326 wants lon, lat
      "ground_points": [[51.5, -0.1], [51.5001, -0.1], [51.5001, -0.0999], [51.5, -0.0999]],
      "ground_crs": "EPSG:4326"}, "ground_points[0] in EPSG:4326: lat -0.1, lon 51.5 lies outside"),
])
def test_a_bad_ground_crs_is_a_manifest_error_naming_the_camera(calibration, message):
    from topview.io.manifest import ManifestError, parse_manifest

    with pytest.raises(ManifestError, match=r"cameras\[0\]\.calibration") as err:
        parse_manifest({"cameras": [{"id": "00001.08853", "calibration": calibration}]})
    assert message in str(err.value)


def test_explicit_mode_fits_the_pinhole_of_a_manifest_homography_too():
    from topview.camera.select import calibrate_clip
    from topview.io.manifest import CalibrationOverride

    override = CalibrationOverride(mode="explicit", homography=np.linalg.inv(CAM.image_from_ground()).tolist())
    cal, _ = calibrate_clip(np.zeros((CAM.height, CAM.width, 3), np.uint8), _drive(np.array([[0.0, 20.0]] * 3)),
                            override)
    assert cal.camera.focal_px == pytest.approx(CAM.focal_px, rel=1e-4)
    assert cal.camera.height_m == pytest.approx(CAM.height_m, rel=1e-4)
    np.testing.assert_allclose(cal.to_ground(CAM.project(np.array([[2.0, 30.0, 0.0]]))[0]), [[2.0, 30.0]], atol=1e-3)


def test_a_surveyed_cameras_visible_ground_is_its_own_bev_counter_clockwise():
    """A surveyed camera's visible ground is in its BEV, as its road users' positions are (the pose places both
    on the map), and is the true camera's, mirrored survey or not; the ring turns counter-clockwise."""
    from topview.camera.survey import fit_survey
    from topview.camera.visible import visible_ground_polygon
    from shapely import Polygon

    ground = np.array([[-5, 10], [5, 10], [6, 40], [-6, 40], [0, 25.0], [3, 18]])
    px, _ = CAM.project(np.column_stack([ground, np.zeros(len(ground))]))
    bev = visible_ground_polygon(Calibration(CAM, "metric", 1.0, {}), CAM.width, CAM.height)
    assert Polygon(bev).exterior.is_ccw and Polygon(bev).area > 100
    for mirror in (1.0, -1.0):
        fit = fit_survey(px, _survey_of(CAM, ground, 30.0, [531000.0, 181000.0], mirror), CAM.width, CAM.height)
        poly = visible_ground_polygon(Calibration(fit.camera, "explicit", 1.0, {}, None, fit.frame), CAM.width,
                                      CAM.height)
        assert Polygon(poly).symmetric_difference(Polygon(bev)).area < 1e-3 * Polygon(bev).area


@needs_data
def test_a_real_surveyed_homography_reads_as_a_pinhole_or_is_refused():
    """ETH's H.txt (a real image <-> ground survey) is a centred pinhole's: the fitted camera reprojects 300 of
    its annotated points within a pixel and stands above the ground looking down. Hotel's is no such camera
    (720 x 576 PAL frames) and gets none: explicit mode would keep its homography."""
    from topview.camera.survey import fit_survey

    def survey(seq):
        root = DATA / "opentraj_eth" / seq
        world = np.loadtxt(root / "obsmat.txt")[:, [2, 4]]
        rc = np.column_stack([world, np.ones(len(world))]) @ np.linalg.inv(np.loadtxt(root / "H.txt")).T
        pick = np.random.default_rng(0).choice(len(world), 300, replace=False)
        return (rc[:, [1, 0]] / rc[:, 2:3])[pick], world[pick]

    fit = fit_survey(*survey("seq_eth"), 640, 480)
    assert fit.rms_px < 1.0 and fit.camera.height_m > 5 and 30 < fit.camera.tilt_deg < 90
    assert fit_survey(*survey("seq_hotel"), 720, 576) is None


def test_the_scale_a_camera_reports_is_the_ground_a_pixel_spans():
    """``scale_m_per_px`` against the closed form of a level pinhole: a pixel u rows off the centre subtends
    cos^2(p) / f radians (p = atan(u / f)), and at depression angle a below the horizontal that spans
    h cos^2(p) / (f sin^2 a) metres of ground along the view; at the image centre a is the tilt."""
    from topview.camera.visible import scale_m_per_px

    cam = PinholeCamera(352, 288, 320.0, 8.0, 15.0, 0.0, 0.0)
    scale = scale_m_per_px(Calibration(cam, "metric", 1.0, {}), cam.width, cam.height)

    def span(v):  # metres per pixel at image row v on the centre column
        p = np.arctan((v + 0.5 - cam.height / 2) / cam.focal_px)
        a = np.radians(cam.tilt_deg) + p
        return cam.height_m * np.cos(p) ** 2 / (cam.focal_px * np.sin(a) ** 2)

    assert scale["centre"] == pytest.approx(span(cam.height / 2), rel=0.01)
    assert scale["bottom_centre"] == pytest.approx(span(cam.height - 1.5), rel=0.01)
    looking_up = PinholeCamera(352, 288, 320.0, 8.0, -5.0, 0.0, 0.0)  # the centre above the horizon: no ground
    assert scale_m_per_px(Calibration(looking_up, "metric", 1.0, {}), 352, 288)["centre"] is None
