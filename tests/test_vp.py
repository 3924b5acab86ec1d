"""VP estimators against synthetic scenes with an exact VP, and their behaviour on bad input."""

import json
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import pytest

from conftest import DATA, needs_data, needs_models, pipeline_module
from topview.cli import main
from topview.synth import make_scene
from topview.synth.clip import camera_look
from topview.synth.render import Renderer
from topview.vp import estimate
from topview.vp.auto import ray_angle_deg
from topview.vp.cnn import WEIGHTS

SEEDS = [21, 22, 23, 24, 25, 26]


def rendered(seed, frame=30):
    scene = make_scene(seed, frames=frame + 1)
    states = np.stack([a.path.states()[frame] for a in scene.agents])
    cam = scene.camera
    img = cv2.resize(Renderer(scene).render(states).image_bgr, (cam.width, cam.height), interpolation=cv2.INTER_AREA)
    return camera_look(img, scene.weather, np.random.default_rng(seed), ("Mon 01 Jun 12:00", "Synthetic")), scene


def synthetic_tracks(scene) -> pd.DataFrame:
    """Ground-truth boxes of the moving vehicles, as a Tracks table (the input the track estimator sees)."""
    from topview.synth.render import visible_boxes

    renderer = Renderer(scene)
    states = np.stack([a.path.states() for a in scene.agents], axis=1)
    rows = []
    for f in range(0, scene.frames, 2):
        boxes, px = visible_boxes(renderer.render(states[f]).ids, len(scene.agents))
        for k in np.flatnonzero(px > 30):
            rows.append((f, k + 1, scene.agents[k].cls, *boxes[k]))
    return pd.DataFrame(rows, columns=["frame", "track_id", "class", "x1", "y1", "x2", "y2"])


@pytest.mark.parametrize("seed", SEEDS)
def test_lines_recover_the_synthetic_road_vp(seed):
    img, scene = rendered(seed)
    g = estimate(img, "lines")
    truth = scene.camera.vanishing_point([0, 1, 0])
    # tolerance: 1.5 deg at the bottom centre (measured: well under 0.5 deg on most seeds)
    assert ray_angle_deg(g.vp, truth, 352, 288) < 1.5, (g.vp, truth, g.extra)
    assert 0 < g.confidence <= 1


def test_tracks_and_auto_recover_the_synthetic_road_vp():
    """Six synthetic scenes, their true visible boxes over 60 frames as the tracks: the track VP's median error
    under 3 deg (measured 1.6; 3.6 with the boxes cut by the frame's edge kept, whose bottom-centres slide along
    the edge), and auto, the trajectories voting among the line VPs, under 2.5 deg on every scene."""
    from topview.vp.tracks import estimate_tracks

    errors, kept = [], []
    for seed in SEEDS:
        img, _ = rendered(seed, frame=0)
        scene = make_scene(seed, frames=60)
        tracks = synthetic_tracks(scene)
        truth = scene.camera.vanishing_point([0, 1, 0])
        g = estimate(img, "tracks", tracks=tracks)
        errors.append(ray_angle_deg(g.vp, truth, 352, 288))
        kept.append(ray_angle_deg(estimate_tracks(tracks, 352, 288, edge_cut=True).vp, truth, 352, 288))
        a = estimate(img, "auto", tracks=tracks)
        assert ray_angle_deg(a.vp, truth, 352, 288) < 2.5, (seed, a.vp, truth)
    assert np.median(errors) < 3.0, errors
    assert np.median(errors) < np.median(kept), (errors, kept)


@pytest.mark.skipif(not WEIGHTS.exists(), reason="VP CNN weights not trained yet")
def test_cnn_lands_near_the_synthetic_vp():
    errs = []
    for seed in SEEDS:
        img, scene = rendered(seed)
        errs.append(ray_angle_deg(estimate(img, "cnn").vp, scene.camera.vanishing_point([0, 1, 0]), 352, 288))
    # the shipped model: 0.87 deg in the median here (the previous, 5,000-frame one 1.79); coarser than the
    # line VPs, see topview/vp/weights/model_card.md
    assert np.median(errs) < 3.0, errs


@pytest.mark.parametrize("method", ["lines", "cnn", "auto", "tracks"])
@pytest.mark.parametrize("kind", ["blank", "noise-free flat", "tiny"])
def test_edge_free_frames_give_low_confidence_not_a_crash(method, kind):
    if method == "cnn" and not WEIGHTS.exists():
        pytest.skip("VP CNN weights not trained yet")
    img = {"blank": np.zeros((288, 352, 3), np.uint8), "noise-free flat": np.full((288, 352, 3), 128, np.uint8),
           "tiny": np.full((8, 8, 3), 50, np.uint8)}[kind]
    g = estimate(img, method)
    assert g.confidence < 0.1
    assert np.all(np.isfinite(g.vp)) and np.all(np.isfinite(g.horizon))


@pytest.mark.parametrize("method", ["lines", "auto"])
def test_soft_textureless_frames_are_not_confident(method):
    """Blurred noise (fog, a smeared lens) has no straight edges, only a few stray LSD segments that meet some VP
    by chance. Over these 18 frames the line confidence was 0.19 in the median and up to 0.96, and auto's up to
    0.67 (a weak line VP within 10 deg of the CNN), before a VP's confidence counted how much support it has and
    the CNN's agreement counted in proportion to the lines' own; now lines 0.07 / at most 0.30, auto at most 0.21."""
    rng = np.random.default_rng(0)
    conf = []
    for size in ((288, 352), (480, 640)):
        for sigma in (3, 5, 10):
            for _ in range(3):
                img = cv2.GaussianBlur(rng.random(size + (3,)).astype(np.float32), (0, 0), sigma)
                img = ((img - img.min()) / (img.max() - img.min()) * 255).astype(np.uint8)
                conf.append(estimate(img, method).confidence)
    assert max(conf) <= 0.35 and np.median(conf) <= 0.15, np.round(conf, 2)


@needs_data
def test_cli_json_is_in_input_pixels_for_any_size(tmp_path, capsys):
    src = cv2.imread(str(DATA / "vp_york_urban" / "010.jpg"))
    out = {}
    for scale in (0.5, 1.0, 1.75):
        path = tmp_path / f"s{scale}.png"
        cv2.imwrite(str(path), cv2.resize(src, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA))
        assert main(["vp", str(path), "--method", "lines", "--json"]) == 0
        out[scale] = json.loads(capsys.readouterr().out)
        assert set(out[scale]) == {"vp", "horizon", "method", "confidence"}
    h1 = np.array(out[1.0]["horizon"])
    for scale in (0.5, 1.75):
        # the horizon row at the image centre scales with the image
        def row(h, s):
            return -(h[0] * 320 * s + h[2]) / h[1]
        assert row(np.array(out[scale]["horizon"]), scale) == pytest.approx(row(h1, 1.0) * scale, rel=0.05, abs=3)


@needs_data
def test_cli_photo_flag_scores_a_handheld_photograph_as_the_evaluation_does(capsys):
    """York Urban 018 (a photograph tilted up): the street-camera priors keep its horizon above the principal point
    and put it 26 image heights from ``gt_data.yml``'s; ``--photo`` drops them, as ``evaluate_vp.py`` does."""
    ev = pipeline_module("evaluate_vp")
    fs = cv2.FileStorage(str(DATA / "vp_york_urban" / "gt_data.yml"), cv2.FILE_STORAGE_READ)
    truth = fs.getNode("horizon_lines").mat()[18]
    errors = {}
    for flags in ([], ["--photo"]):
        assert main(["vp", str(DATA / "vp_york_urban" / "018.jpg"), "--method", "lines", "--json", *flags]) == 0
        errors[bool(flags)] = ev.horizon_error(json.loads(capsys.readouterr().out)["horizon"], truth, 640, 480)
    assert errors[True] < 0.02 and errors[False] > 1.0, errors


def test_unknown_method_lists_choices():
    with pytest.raises(ValueError, match="cnn, lines, tracks, motion, auto"):
        estimate(np.zeros((10, 10, 3), np.uint8), "magic")


def test_auto_keeps_the_horizon_when_the_traffic_votes_for_a_far_vp(tmp_path):
    """A short synthetic clip whose turning car makes the trajectories vote for a VP far outside the image: the
    horizon stays where the lines put it (it used to swing through that VP, below the image)."""
    import json

    from topview.cli.inputs import frame_and_tracks
    from topview.io.manifest import parse_manifest
    from topview.synth import make_scene, render_clip
    from topview.vp import estimate as estimate_vp

    from topview.demo import DEMO_CAMERAS, DEMO_START

    seed, weather, pose = DEMO_CAMERAS[0]  # the demo's first camera, tracked for its first 2 s only
    clip = render_clip(make_scene(seed, frames=250, weather=weather), tmp_path, pose, DEMO_START)
    truth = json.loads(clip.truth_json.read_text())
    manifest = parse_manifest({"detector": {"model": "replay:auto?noise=0.03&miss=0.1&fp=0.3&seed=1"}})
    frame, tracks, motion = frame_and_tracks(str(clip.video), manifest, 50, with_tracks=True)
    g = estimate_vp(frame, "auto", tracks=tracks, motion=motion)
    h, w = frame.shape[:2]
    a, b, c = g.horizon
    ta, tb, tc = truth["horizon"]
    assert abs(-(a * w / 2 + c) / b - (-(ta * w / 2 + tc) / tb)) < 0.05 * h


def test_auto_trusting_the_traffic_over_the_lines_keeps_their_horizon_for_a_far_vp(monkeypatch):
    """Where the trajectories disagree with the lines and win, a far trajectory VP (traffic across the view) gives
    the road's direction on the lines' horizon; a near one takes the horizon through it. Before, the far one moved
    the horizon through itself: JamCam 07450's night clip, with YOLOX on a 416x352 input, got a horizon 2,400 px
    above the frame, a tilt of 83 deg."""
    import topview.vp.auto as auto
    from topview.vp.types import SceneGeometry

    w, h = 352, 288
    horizon = np.array([-0.0037, 0.99999, -109.45])  # the lines' (07450's night clip)
    horizon = horizon / np.hypot(*horizon[:2])
    lines = SceneGeometry(np.array([190.2, 110.2]), horizon, "lines", 0.12, {"vps": []})
    monkeypatch.setattr(auto, "estimate_lines", lambda *a, **k: lines)
    monkeypatch.setattr(auto, "ground_candidates", lambda g: [])
    monkeypatch.setattr(auto, "_track_vote", lambda *a, **k: (None, 0.0))  # no line VP is the traffic's
    for traffic_vp, far in (([-53831.8, -2562.6], True), ([20.0, 95.0], False)):
        tracks = SceneGeometry(np.array(traffic_vp), np.array([0, 1.0, -traffic_vp[1]]), "tracks", 0.33, {})
        monkeypatch.setattr(auto, "estimate_tracks", lambda *a, _t=tracks, **k: _t)
        g = auto.estimate_auto(np.zeros((h, w, 3), np.uint8), tracks=pd.DataFrame({"track_id": [1]}))
        assert g.extra["lines_vs_hint_deg"] > auto.AGREE_DEG
        assert g.confidence == pytest.approx(0.33 * 0.8)
        assert abs(g.horizon @ [*g.vp, 1]) < 1e-6 * np.hypot(*g.vp)  # the VP lies on the horizon
        if far:
            np.testing.assert_allclose(g.horizon, horizon)
            d_vp = (g.vp - [w / 2, h / 2]) / np.linalg.norm(g.vp - [w / 2, h / 2])
            d_traffic = (np.array(traffic_vp) - [w / 2, h / 2]) / np.linalg.norm(np.array(traffic_vp) - [w / 2, h / 2])
            assert d_vp @ d_traffic > np.cos(np.radians(3))  # the traffic's direction, seen from the centre
        else:
            np.testing.assert_allclose(g.vp, traffic_vp)
            assert abs(g.horizon[:2] @ horizon[:2]) == pytest.approx(1)  # the lines' tilt, moved through the VP


@pytest.mark.skipif(not WEIGHTS.exists(), reason="VP CNN weights not trained yet")
def test_the_exported_networks_folded_stem_computes_the_normalised_network_up_to_the_frames_border():
    """The export folds the input normalisation into the stem; the frame's border, where the stem's zero padding
    meets normalised values, is where a careless fold differs, so edges are drawn along all four sides."""
    import torch

    from topview.vp.cnn import edges_300, folded_network, load_model

    model = load_model()
    edges = np.stack([edges_300(rendered(s)[0]) for s in SEEDS[:2]] + [np.zeros((300, 300), np.uint8)])
    edges[:, [0, -1], :] = 255
    edges[:, :, [0, -1]] = 255
    edges[2, 100:200, 100:200] = 255
    with torch.inference_mode():
        x = torch.from_numpy(edges)
        reference = model(model.normalise(x)).numpy()
        folded = folded_network(model)(x).numpy()
    assert np.ptp(reference, axis=0).max() > 0.01  # the frames give different VPs: the comparison can tell
    np.testing.assert_allclose(folded, reference, atol=1e-5)


@pytest.mark.skipif(not WEIGHTS.exists(), reason="VP CNN weights not trained yet")
def test_onnx_export_matches_torch_and_a_stale_export_is_not_used(tmp_path):
    """The shipped ONNX network (the default backend) gives the torch network's VP; an export of other weights
    is refused by its recorded sha256 and auto falls back to torch."""
    import shutil

    from topview.vp.cnn import CnnVP, edges_300

    edges = np.stack([edges_300(rendered(s)[0]) for s in SEEDS[:3]])
    fast, slow = CnnVP(backend="auto"), CnnVP(backend="torch")
    assert fast.backend == "onnx"
    np.testing.assert_allclose(fast.predict_normalised(edges), slow.predict_normalised(edges), atol=1e-4)
    other = tmp_path / "vp_mobilenet_v2.pt"
    shutil.copy(WEIGHTS, other)
    shutil.copy(WEIGHTS.with_suffix(".onnx"), tmp_path / "vp_mobilenet_v2.onnx")
    with open(other, "ab") as f:  # same tensors, other bytes: the export no longer matches
        f.write(b"\0")
    assert CnnVP(other, backend="auto").backend == "torch"
    with pytest.raises(FileNotFoundError, match="stale"):
        CnnVP(other, backend="onnx")


@needs_data
@needs_models
def test_auto_never_puts_the_horizon_below_a_street_camera(tmp_path):
    """The 08926 JamCam clip (a junction): over its first 5 s the traffic used to vote for a line VP below the
    image centre, and the horizon went through it, i.e. a camera tilted 15 degrees up. A street camera looks
    down: the horizon stays above the principal point."""
    from conftest import ROOT
    from topview.cli.inputs import frame_and_tracks
    from topview.io.manifest import load_manifest

    clip = DATA / "jamcam_labelled" / "videos" / "2019-06-28_13-03-14.659770_00001.08926.mp4"
    frame, tracks, motion = frame_and_tracks(str(clip), load_manifest(ROOT / "data_manifest.yaml"), 125,
                                              with_tracks=True)
    g = estimate(frame, "auto", tracks=tracks, motion=motion)
    h, w = frame.shape[:2]
    a, b, c = g.horizon
    assert a * w / 2 + b * h / 2 + c > 0, g.horizon  # the centre lies below the horizon


@pytest.mark.parametrize("bent_deg", [0.0, 0.5])
def test_the_zenith_is_refitted_without_a_kerb_running_to_the_road_vp(bent_deg):
    """A long kerb running up the image under the road VP is nearly vertical: in the zenith's RANSAC it outweighs
    six short poles and drags the zenith 240 px off (the focal length from it 6% short). Refitted without the
    segments through the road VP, the zenith is the poles' own. A kerb the lens bends 0.9 deg off the road VP
    (BrnoCompSpeed session2_left's guard rail) is left out too."""
    from topview.camera.pinhole import PinholeCamera
    from topview.vp.lines import _zenith_without_ground_lines, ransac_vp

    cam = PinholeCamera(352, 288, 383.0, 10.0, 11.7, -16.0, 1.6)
    zenith, road = cam.vanishing_point([0, 0, 1]), cam.vanishing_point([0, 1, 0])
    poles = []
    for x in (40, 80, 120, 160, 200, 320):
        p = np.array([x, 175.0])
        poles.append([*p, *(p - 25 * (zenith - p) / np.linalg.norm(zenith - p))])
    foot = np.array([275.0, 286.0])
    a = np.radians(bent_deg)
    up = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]) @ ((road - foot) / np.linalg.norm(road - foot))
    kerb = [*foot, *(foot + 200 * up)]
    seg = np.array(poles + [kerb])
    rng = np.random.default_rng(0)
    z, inl, support = ransac_vp(seg, rng, 1500, 1.5)
    assert np.linalg.norm(z[:2] / z[2] - zenith) > 100  # the kerb wins the plain RANSAC
    z, inl, _ = _zenith_without_ground_lines(seg, z, inl, support, [(np.append(road, 1.0), 100.0)],
                                            np.array([176.0, 144.0]), rng, 1500, 1.5)
    assert np.linalg.norm(z[:2] / z[2] - zenith) < 5, z


def test_each_trajectory_gets_one_vote_for_the_road_vp():
    """Three cars driving along the road outvote one bus crossing near the camera, however far the bus travels
    in the image (weighted by pixel travel, the bus's 350 px beat the cars' 3 x 40 px)."""
    from topview.vp.auto import _track_vote

    road_vp, cross_vp = np.array([200.0, 50.0]), np.array([5000.0, 60.0])
    rows = []
    for track_id, x0 in ((1, 60.0), (2, 180.0), (3, 330.0)):  # cars: 40 px each toward the road VP
        start = np.array([x0, 300.0])
        step = (road_vp - start) / np.linalg.norm(road_vp - start) * 4
        rows += [(f, track_id, "car", *(start + f * step)) for f in range(11)]
    start = np.array([0.0, 250.0])  # the bus: 350 px toward the cross VP
    step = (cross_vp - start) / np.linalg.norm(cross_vp - start) * 35
    rows += [(f, 4, "bus", *(start + f * step)) for f in range(11)]
    t = pd.DataFrame(rows, columns=["frame", "track_id", "class", "x", "y"])
    tracks = t.assign(x1=t["x"] - 10, x2=t["x"] + 10, y1=t["y"] - 15, y2=t["y"])
    best, share = _track_vote([cross_vp, road_vp], tracks, (640, 480))
    assert best == 1 and share == pytest.approx(0.75)


def test_short_posts_are_kept_for_the_zenith_on_a_large_frame():
    """On a 1080p frame 2.5% of the diagonal is 55 px: a roadside post 30 px tall is kept (near-vertical, for the
    zenith), a road marking as short is not."""
    from topview.vp.lines import ZENITH_MIN_SEGMENT_PX, detect_segments

    img = np.full((1080, 1920), 90, np.uint8)
    cv2.rectangle(img, (400, 500), (405, 530), 230, -1)  # a post, 30 px tall
    cv2.rectangle(img, (1000, 700), (1030, 705), 230, -1)  # a marking, 30 px long
    cv2.rectangle(img, (200, 200), (202, 300), 230, -1)  # a pole, 100 px: kept either way
    seg = detect_segments(img)
    assert len(seg) and all(abs(s[3] - s[1]) > 90 for s in seg)  # only the pole's edges
    seg = detect_segments(img, min_vertical_px=ZENITH_MIN_SEGMENT_PX)
    mid = (seg[:, :2] + seg[:, 2:]) / 2
    assert ((np.abs(mid[:, 0] - 402) < 5) & (np.abs(mid[:, 1] - 515) < 5)).any()  # the post
    assert not ((np.abs(mid[:, 1] - 702) < 5) & (np.abs(mid[:, 0] - 1015) < 20)).any()  # not the marking


def test_zenith_polar_is_the_horizon_of_a_known_camera():
    from topview.camera.pinhole import PinholeCamera

    cam = PinholeCamera(640, 480, 700.0, 5.0, 25.0, 10.0, 4.0, cx=300.0, cy=260.0)
    zenith = cam.vanishing_point([0.0, 0.0, 1.0])
    polar = pipeline_module("evaluate_vp").zenith_polar(zenith, cam.focal_px, [cam.K[0, 2], cam.K[1, 2]])
    xs = np.array([0.0, 640.0])
    y = lambda line: -(line[0] * xs + line[2]) / line[1]  # noqa: E731
    assert np.max(np.abs(y(polar) - y(cam.horizon()))) < 1e-6 * 480


@needs_data
def test_york_yml_horizon_is_its_zenith_polar_at_the_image_width():
    """How the benchmark's own horizon was made (why it disagrees with the line through YUD's horizontal VPs):
    under f = 640 px it is its zenith's polar line on every image; under YUD's calibrated f it is not."""
    ev = pipeline_module("evaluate_vp")
    root = DATA / "vp_york_urban"
    fs = cv2.FileStorage(str(root / "gt_data.yml"), cv2.FILE_STORAGE_READ)
    horizons, zeniths = fs.getNode("horizon_lines").mat(), fs.getNode("zeniths").mat()
    meta = json.loads((root / "yud_full_gt_joined.json").read_text())
    for f_of, bound in ((lambda K: 640.0, lambda e: e.max() < 0.002), (lambda K: K[0, 0], lambda e: e.max() > 0.03)):
        errors = []
        for i, m in enumerate(meta):
            K = np.array(m["K"])
            errors.append(ev.horizon_error(ev.zenith_polar(zeniths[i], f_of(K), K[:2, 2]), horizons[i], 640, 480))
        assert bound(np.array(errors)), max(errors)


@needs_data
def test_a_photographs_horizon_leaning_on_its_zenith_is_nearer_both_york_truths():
    """York Urban, every third image: the horizon with a :data:`PHOTO_ZENITH_WEIGHT` share of the zenith's polar
    line (f = the image width) against the horizontal VPs' alone, scored against both truths (``gt_data.yml`` and
    the line through YUD's labelled VPs). Measured on these 34 images: mean error 0.030 -> 0.025 and 0.0126 ->
    0.0112 of the height, AUC 87.9% -> 90.0% and 95.0% -> 95.5%."""
    import topview.vp.lines as lines

    ev = pipeline_module("evaluate_vp")
    root = DATA / "vp_york_urban"
    fs = cv2.FileStorage(str(root / "gt_data.yml"), cv2.FILE_STORAGE_READ)
    yml = fs.getNode("horizon_lines").mat()
    meta = json.loads((root / "yud_full_gt_joined.json").read_text())
    images = range(0, len(meta), 3)
    frames = {i: cv2.imread(str(root / Path(meta[i]["image"]).name)) for i in images}
    errors = {}
    for weight in (0.0, lines.PHOTO_ZENITH_WEIGHT):
        found = {i: lines.estimate_lines(frames[i], looks_down=False, zenith_weight=weight) for i in images}
        errors[weight] = np.array([[ev.horizon_error(found[i].horizon, yml[i], 640, 480),
                                    ev.horizon_error(found[i].horizon, ev.yud_vp_horizon(meta[i]), 640, 480)]
                                   for i in images])
    # the evaluation's rebuilt horizons (any share, from the recorded heights) are the estimator's own
    g = found[0]
    rebuilt = ev.horizon_with_zenith_share(g.extra["horizon_offsets_px"], lines.PHOTO_ZENITH_WEIGHT, 640, 480)
    assert ev.horizon_error(rebuilt, g.horizon, 640, 480) < 1e-9
    alone, leaning = errors[0.0], errors[lines.PHOTO_ZENITH_WEIGHT]
    assert (leaning.mean(axis=0) < alone.mean(axis=0) * 0.95).all(), (alone.mean(axis=0), leaning.mean(axis=0))
    assert ev.auc(leaning[:, 0]) >= 0.89 and ev.auc(leaning[:, 1]) >= 0.945


@pytest.mark.parametrize("bf16", [False, True])
def test_vp_training_returns_its_best_epoch(bf16):
    """``pipelines/train_vp.py``'s loop: the state it returns is the one with the best validation loss, and the
    training loss falls, in float32 and under bfloat16 autocast (a few random edge frames and targets, the trunk
    untrained: a check of the loop only)."""
    import torch

    from topview.vp.cnn import build_model, log_cosh

    train_vp = pipeline_module("train_vp")
    fit, frozen_features, predict = train_vp.fit, train_vp.frozen_features, train_vp.predict

    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    edges = (rng.random((24, 300, 300)) > 0.9).astype(np.uint8) * 255
    target = torch.from_numpy(rng.uniform(0.2, 0.8, (24, 2))).float()
    idx = {"train": np.arange(16), "val": np.arange(16, 20), "test": np.arange(20, 24)}
    model = build_model(14)
    feats = frozen_features(model, edges, 11)
    history, best, state = fit(model, feats, target, idx, 11, epochs=6, patience=10, batch=8, lr=3e-3, rng=rng,
                               bf16=bf16)
    assert len(history) == 6 and history[-1]["train_logcosh"] < history[0]["train_logcosh"]
    assert best == min(h["val_logcosh"] for h in history)
    model.load_state_dict(state)
    val = float(log_cosh(torch.from_numpy(predict(model, feats, idx["val"], 11)), target[16:20]))
    assert val == pytest.approx(best, rel=1e-5)
    # a spent time budget ends the run after the epoch it is in, and the card's stopping rule says so
    history, _, _ = fit(model, feats, target, idx, 11, epochs=6, patience=10, batch=8, lr=3e-3, rng=rng,
                        bf16=bf16, max_seconds=0)
    assert len(history) == 1 and train_vp.stop_reason(history, 5, 6).startswith("the time budget")


def test_vp_training_stop_reason():
    stop_reason = pipeline_module("train_vp").stop_reason
    curve = [{"val_logcosh": v} for v in (5, 3, 2, 2.5, 2.2, 2.1, 2.4, 2.3)]
    assert stop_reason(curve, 5, 100).startswith("early stopping") and "after epoch 3" in stop_reason(curve, 5, 100)
    assert stop_reason(curve[:6], 5, 6) == "the epoch limit (6)"
    assert stop_reason(curve[:6], 5, 100).startswith("the time budget, 3 epochs after the best")


def test_vp_model_card_is_written_three_ways(tmp_path):
    """The card a training run leaves beside its weights: the JSON read back whole, the loss curve a PNG, the
    Markdown carrying the run's own stopping rule and test figures."""
    card = {"data": {"synthetic": "20 frames from 10 scenes", "real": "4 frames (2 and their mirror images)",
                     "real_clips": ["a.mp4"], "split": "by scene", "train_frames": 16, "val_frames": 4,
                     "test_frames": 4},
            "input": "grey 300x300 Canny edges", "trunk_blocks": 14, "frozen_blocks": 11, "precision": "bf16",
            "batch": 256, "lr": 0.001, "epochs_run": 3, "stopped": "early stopping: 5 epochs without ...",
            "best_val_logcosh": 0.002, "test_normalised_mse": 0.00123,
            "test_normalised_mse_by_weather": {"day": 0.001, "night": 0.0012, "rain": 0.0015},
            "test_median_angle_deg_at_bottom_centre": 0.987, "paper_mse": {"day": 0.038, "night": 0.045,
                                                                          "adverse_weather": 0.06},
            "history": [{"epoch": e, "train_logcosh": 0.01 / e, "val_logcosh": 0.005 / e} for e in (1, 2, 3)]}
    pipeline_module("train_vp").write_model_card(tmp_path, card)
    assert json.loads((tmp_path / "model_card.json").read_text()) == card
    curve = cv2.imread(str(tmp_path / "loss_curve.png"))
    assert curve is not None and curve.shape[0] > 100
    md = (tmp_path / "model_card.md").read_text()
    assert "stopped by early stopping" in md and "0.00123" in md and "0.99 deg" in md and "a.mp4" in md


def test_vp_training_frames_are_rendered_once_and_reused(tmp_path):
    """A larger training set renders only what the cache lacks: a second call reads the chunk back unchanged."""
    make_dataset = pipeline_module("train_vp").make_dataset
    first = make_dataset(3, 2, tmp_path)
    assert first["edges"].shape == (6, 300, 300) and first["scene"].tolist() == [0, 0, 1, 1, 2, 2]
    assert all((e > 0).mean() > 0.005 for e in first["edges"])  # edge maps of rendered streets, not blanks
    (chunk,) = tmp_path.glob("*.npz")
    stamp = chunk.stat().st_mtime_ns
    again = make_dataset(3, 2, tmp_path)
    assert chunk.stat().st_mtime_ns == stamp
    assert np.array_equal(again["edges"], first["edges"]) and np.array_equal(again["vp"], first["vp"])


@needs_data
@needs_models
def test_vp_training_real_frames_labelled_by_auto(tmp_path, capsys):
    """Real training frames: a clip whose road VP ``auto`` finds with confidence gives frames and their mirror
    images (VP x -> 1 - x); an empty and a non-video file are left out with their reason, not raised."""
    import cv2

    (tmp_path / "empty.mp4").write_bytes(b"")
    (tmp_path / "text.mp4").write_text("not a video")
    clip = DATA / "jamcam_clips" / "00001.09731-clip4.mp4"
    got = pipeline_module("train_vp").self_labelled_frames([tmp_path / "empty.mp4", tmp_path / "text.mp4", clip], 2,
                                                      (np.array([-1.0, -1.0]), np.array([2.0, 2.0])))
    out = capsys.readouterr().out
    assert "empty.mp4: left out" in out and "text.mp4: left out" in out
    assert len(got["vp"]) == 4 and set(got["source"]) == {clip.name, clip.name + " (mirrored)"}
    seen, mirrored = got["vp"][0::2], got["vp"][1::2]
    np.testing.assert_allclose(mirrored[:, 0], 1 - seen[:, 0])
    np.testing.assert_allclose(mirrored[:, 1], seen[:, 1])
    # the dual carriageway of this camera runs up the middle of the view to a VP near its top (checked by eye)
    assert 0.4 < seen[0, 0] < 0.7 and -0.1 < seen[0, 1] < 0.3
    # a mirrored frame's edges are the frame's edges mirrored (Canny is symmetric up to ties)
    assert (got["edges"][1] == cv2.flip(got["edges"][0], 1)).mean() > 0.97


def test_vp_training_features_are_cached_by_content(tmp_path, capsys):
    """The frozen blocks' features are kept beside the frames: the same frames and weights read them back
    unchanged; one changed pixel computes (and keeps) a new set."""
    import torch

    from topview.vp.cnn import build_model

    frozen_features = pipeline_module("train_vp").frozen_features
    torch.manual_seed(0)
    model = build_model(14)
    edges = (np.random.default_rng(0).random((3, 300, 300)) > 0.9).astype(np.uint8) * 255
    first = frozen_features(model, edges, 11, cache=tmp_path)
    again = frozen_features(model, edges, 11, cache=tmp_path)
    assert "read from" in capsys.readouterr().out.splitlines()[-1]
    assert torch.equal(first, again) and first.dtype == torch.float16 and len(list(tmp_path.glob("*.npy"))) == 1
    edges[0, 0, 0] ^= 255
    other = frozen_features(model, edges, 11, cache=tmp_path)
    assert "computed" in capsys.readouterr().out and len(list(tmp_path.glob("*.npy"))) == 2
    assert torch.equal(other[1:], first[1:]) and not torch.equal(other[0], first[0])


def test_elevation_of_vps_against_a_known_camera():
    """A ground direction's VP lies on the horizon (0 deg), whatever its distance, even at infinity; a direction
    10 deg below the ground plane measures 10 deg under the true focal length."""
    from topview.camera.pinhole import PinholeCamera
    from topview.vp.lines import elevation_deg

    cam = PinholeCamera(352, 288, 383.0, 10.0, 11.7, -16.0, 1.6)
    horizon = cam.horizon()
    for yaw in (0.0, 40.0, 89.9):
        d = [np.sin(np.radians(yaw)), np.cos(np.radians(yaw)), 0.0]
        assert elevation_deg(cam.vanishing_point(d), horizon, 352, 288, cam.focal_px) < 1e-6
    far = cam.K @ cam.R @ np.array([1.0, 0.0, 0.0])  # the homogeneous VP of the X axis (third coordinate ~0)
    assert elevation_deg(far, horizon, 352, 288, cam.focal_px) < 1e-6
    down = [0.0, np.cos(np.radians(10)), -np.sin(np.radians(10))]
    assert elevation_deg(cam.vanishing_point(down), horizon, 352, 288, cam.focal_px) == pytest.approx(10, abs=1e-6)


@needs_data
def test_the_road_vp_is_chosen_on_the_horizon():
    """JamCam 07458 (Shaftesbury Ave, a street running away to the upper left, buses and a truck parked along
    it): the best-supported line VP in the lower half is 9 deg below the horizon of the same lines (parked
    vehicles' roof edges), and chosen as the road VP it gave a road across the view and no focal length (the
    zenith and that VP are not orthogonal). Only VPs on the horizon are ground directions."""
    from topview.camera.view import clip_background
    from topview.vp.lines import ON_HORIZON_DEG, elevation_deg, estimate_lines

    frame = clip_background(DATA / "jamcam_clips" / "00001.07458-clip8.mp4")
    h, w = frame.shape[:2]
    g = estimate_lines(frame)
    elevations = [elevation_deg(v, g.horizon, w, h) for v in g.extra["vps"]]
    assert max(elevations) > 6  # the off-horizon family is there...
    assert elevation_deg(g.vp, g.horizon, w, h) <= ON_HORIZON_DEG  # ...and not chosen
    assert g.vp[0] < w / 2 and g.vp[1] < h / 2, g.vp  # the street runs to the upper left


def test_a_road_vp_far_from_where_the_traffic_points_is_warned_of():
    """auto's road VP 90 deg from the motion VP (the cross street's lines chosen on a clip too short for its
    trajectories to vote, as on 03601's first 20 frames) is named; within 30 deg, or against evidence too weak to
    count, it is not."""
    from topview.vp.auto import evidence_disagreement
    from topview.vp.types import SceneGeometry, horizontal_line_through

    def chosen(vp, **evidence):
        vp = np.asarray(vp, float)
        return SceneGeometry(vp, horizontal_line_through(vp), "auto", 0.3, evidence)

    cross = [-33600.0, 181.0]  # far left: the road would run across the view
    moving = {"vp": [226.0, 51.0], "confidence": 0.4}
    said = evidence_disagreement(chosen(cross, motion=moving), 352, 288)
    assert said is not None and "the features on the vehicles" in said and "[226, 51]" in said
    assert evidence_disagreement(chosen([200.0, -70.0], motion=moving), 352, 288) is None  # ~8 deg apart
    assert evidence_disagreement(chosen(cross, motion={**moving, "confidence": 0.1}), 352, 288) is None
    tracked = {"vp": [226.0, 51.0], "confidence": 0.5}
    assert "trajectories" in evidence_disagreement(chosen(cross, tracks=tracked), 352, 288)
    assert evidence_disagreement(chosen(cross), 352, 288) is None  # no traffic evidence: nothing to hold it to


def _line_angle_deg(line) -> float:
    """Direction of the image line a*x + b*y + c = 0, in degrees in [-90, 90)."""
    return (np.degrees(np.arctan2(-line[0], line[1])) + 90) % 180 - 90



_PERTURBED = {"blurred 0.5 px": lambda img: cv2.GaussianBlur(img, (0, 0), 0.5),
              "shifted 0.5 px": lambda img: cv2.warpAffine(img, np.float32([[1, 0, 0.5], [0, 1, 0.5]]),
                                                           img.shape[1::-1], flags=cv2.INTER_LINEAR,
                                                           borderMode=cv2.BORDER_REPLICATE)}


@needs_data
@pytest.mark.parametrize("session, perturbed", [("session3_center", "shifted 0.5 px"),
                                                ("session3_center", "blurred 0.5 px"),
                                                ("session3_left", "blurred 0.5 px"),
                                                ("session3_right", "shifted 0.5 px"),
                                                ("session3_right", "blurred 0.5 px"),
                                                ("session0_center", None)])
def test_a_zenith_that_would_roll_a_street_camera_is_refused(session, perturbed):
    """Half a pixel of shift or of blur turned up near-vertical families in these BrnoCompSpeed stills (branches,
    lens-bent kerbs) that, taken as the zenith, rolled the horizon 8.4-18.3 deg where the truth-fitted cameras roll
    1.1-1.9 deg. Such a zenith is refused, and recorded: the horizon is then within 3 deg of the truth-fitted one's
    direction (it was 8-20 deg off). session0_center's own still, the most rolled zenith kept (5.1 deg; its
    truth-fitted camera 2.8 deg), keeps its zenith."""
    from topview.vp.lines import MAX_ZENITH_ROLL_DEG, estimate_lines

    opt = json.loads((DATA / "brnocompspeed" / "results_camera_calibrations.json").read_text())[session][
        "dubska_optimal_calib"]
    truth = np.cross([*opt["vp1"][:2], 1.0], [*opt["vp2"][:2], 1.0])  # the horizon through the two VPs
    img = cv2.imread(str(DATA / "brnocompspeed" / "dataset" / session / "screen.png"))
    g = estimate_lines(_PERTURBED[perturbed](img) if perturbed else img)
    refused = g.extra["zenith_refused"]
    if perturbed is None:
        assert refused is None and g.extra["zenith"] is not None
        return
    assert refused is not None and refused["roll_deg"] > MAX_ZENITH_ROLL_DEG and g.extra["zenith"] is None
    off = abs((_line_angle_deg(g.horizon) - _line_angle_deg(truth) + 90) % 180 - 90)
    assert off < 3.0, (off, refused)


@needs_data
def test_calibration_json_says_which_zenith_was_refused():
    """The camera of a still whose zenith was refused says so: `zenith_refused` in calibration.json, and its focal
    length then comes from another cue (here the field-of-view prior), not the rolled family's."""
    from topview.camera.select import calibrate_clip

    img = cv2.imread(str(DATA / "brnocompspeed" / "dataset" / "session3_right" / "screen.png"))
    none = pd.DataFrame(columns=["frame", "track_id", "class", "x1", "y1", "x2", "y2"])
    cal, _ = calibrate_clip(_PERTURBED["shifted 0.5 px"](img), none, None, lens="off")
    record = cal.as_json()
    assert record["zenith_refused"]["roll_deg"] > 6 and "vertical VP" not in record["focal_source"], record
    cal, _ = calibrate_clip(cv2.imread(str(DATA / "brnocompspeed" / "dataset" / "session0_center" / "screen.png")),
                            none, None, lens="off")
    assert cal.as_json()["zenith_refused"] is None
