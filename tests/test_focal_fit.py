"""The focal length refined where broken lines (a length along the road) and the other sizes disagree."""

import json
from types import SimpleNamespace

import cv2
import numpy as np
import pandas as pd
import pytest

from conftest import DATA, needs_data, needs_models
from test_dashes import CZECH, _painted_road
from topview.camera.calibrate import unit_camera
from topview.camera.dashes import dashed_lines, pattern_duties, under_camera
from topview.camera.focal_fit import REFINED_SOURCE, fit_focal, other_focal_cameras
from topview.camera.pinhole import PinholeCamera
from topview.camera.select import calibrate_clip
from topview.vp import estimate

NO_ROAD_USERS = pd.DataFrame(columns=["frame", "track_id", "class", "x1", "y1", "x2", "y2"])


def _fake_calibration(focal_px: float, true_focal: float, person_err: float = 0.03):
    """Sizes of a view seen at ``true_focal``: a person's camera height that does not move with the focal length
    (10 m), and a broken line's that goes as its inverse to the 0.8 (10 m at the truth)."""
    dash = 10.0 * (true_focal / focal_px) ** 0.8
    return SimpleNamespace(camera=SimpleNamespace(focal_px=focal_px),
                           evidence={"height_estimates_m": [10.0, dash],
                                     "height_errors_m": [10.0 * person_err, 0.02 * dash], "along_road_share": 0.7})


def test_the_focal_length_that_makes_the_sizes_agree_is_found():
    """From a field-of-view prior 30% short (a log error of 0.3 stated), the fit lands within 3% of the truth and
    states a smaller error than the prior's; the stated error covers the miss."""
    truth = 1000.0
    base = _fake_calibration(700.0, truth)
    fit = fit_focal(lambda f: _fake_calibration(f, truth), base, 0.3)
    found = 700.0 * fit.factor
    assert found == pytest.approx(truth, rel=0.03)
    assert fit.rel_error < 0.3 and abs(np.log(found / truth)) < 2 * fit.rel_error
    assert fit.calibration.camera.focal_px == pytest.approx(found)


def test_sizes_that_agree_leave_the_focal_length_alone():
    """Within one stated error of each other the sizes say nothing about the focal length: no refinement."""
    assert fit_focal(lambda f: _fake_calibration(f, 1000.0), _fake_calibration(1000.0, 1000.0), 0.3) is None
    # nor without broken lines among the sizes
    none = _fake_calibration(700.0, 1000.0)
    none.evidence["along_road_share"] = 0.0
    assert fit_focal(lambda f: _fake_calibration(f, 1000.0), none, 0.3) is None


def test_a_firm_focal_length_is_weighed_against_the_sizes():
    """A focal length from the vertical VP stated to 3% moves toward the sizes' 1.43x only as far as the two
    errors weigh: in log, the sizes' pull (0.8 log 1.43, stated to 3.6%) against the prior's 3% settles at
    0.31 of the way (1.116x), where a loose prior lets it go the whole way."""
    firm = fit_focal(lambda f: _fake_calibration(f, 1000.0), _fake_calibration(700.0, 1000.0), 0.03)
    pull, sizes_var, prior_var = np.log(1000 / 700), 0.03 ** 2 + 0.02 ** 2, 0.03 ** 2
    expected = np.exp(0.64 / sizes_var * pull / (0.64 / sizes_var + 1 / prior_var))
    assert firm.factor == pytest.approx(expected, rel=0.01)
    assert firm.rel_error < 0.03


def test_the_same_dashes_measured_under_another_camera():
    """A broken line found under one focal length and measured again under another (under_camera) has the period
    that looking for it again under that camera finds, within 1%. Looking again can miss a line (here under
    600 px), so the pipeline's fit measures the lines it found once: none comes and goes between the tried focal
    lengths."""
    cam = PinholeCamera(960, 540, 1000.0, 8.0, 14.0, 0.0, 0.5)
    img = _painted_road({-5.25: None, -1.75: (3.0, 6.0), 1.75: (6.0, 12.0), 5.25: None}, camera=cam)
    g = estimate(img, "lines")
    unit, ev = unit_camera(g.vp, g.horizon, 960, 540, focal_px=800.0)
    found = dashed_lines(img, unit, g.vp, ev["road_yaw_deg"], pattern_duties(CZECH))
    assert len(found) == 2 and all(d.pair_px.shape == (d.pairs, 2, 2) for d in found)
    for focal in (600.0, 1000.0, 1300.0):
        other, ev_other = unit_camera(g.vp, g.horizon, 960, 540, focal_px=focal)
        again = dashed_lines(img, other, g.vp, ev_other["road_yaw_deg"], pattern_duties(CZECH))
        moved = np.array([under_camera(d, other).period for d in found])
        assert len(again) >= 1  # (under 600 px one of the two lines is missed: why the fit measures, not looks)
        for d in again:
            assert np.min(np.abs(moved / d.period - 1)) < 0.01, (focal, moved, d.period)


def test_a_line_missed_under_one_focal_length_is_found_under_another():
    """Under 600 px one of the road's two broken lines is missed (above); looked for also under 0.7x and 1.4x
    that focal length (other_focal_cameras), both are found and measured under the 600 px camera: each period
    within 1% of what its dashes measure there when found under 800 px, one line on each side of the camera. A
    line found only elsewhere needs two clean pairs (dashes.MIN_PAIRS_ELSEWHERE)."""
    cam = PinholeCamera(960, 540, 1000.0, 8.0, 14.0, 0.0, 0.5)
    img = _painted_road({-5.25: None, -1.75: (3.0, 6.0), 1.75: (6.0, 12.0), 5.25: None}, camera=cam)
    g = estimate(img, "lines")
    duties = pattern_duties(CZECH)
    short, ev = unit_camera(g.vp, g.horizon, 960, 540, focal_px=600.0)
    alone = dashed_lines(img, short, g.vp, ev["road_yaw_deg"], duties)
    assert len(alone) == 1
    both = dashed_lines(img, short, g.vp, ev["road_yaw_deg"], duties,
                        also_under=other_focal_cameras(g.vp, g.horizon, 960, 540, 600.0))
    assert len(both) == 2 and min(d.pairs for d in both) >= 2
    assert np.sign(both[0].offset) != np.sign(both[1].offset)
    longer, ev_longer = unit_camera(g.vp, g.horizon, 960, 540, focal_px=800.0)
    at_800 = [under_camera(d, short) for d in dashed_lines(img, longer, g.vp, ev_longer["road_yaw_deg"], duties)]
    for d in both:
        assert np.min([abs(o.period / d.period - 1) for o in at_800]) < 0.01
    # the line found under 600 px keeps its place, with at least as many pairs as it had
    kept = [d for d in both if abs(d.offset - alone[0].offset) < 0.1]
    assert len(kept) == 1 and kept[0].pairs >= alone[0].pairs


@pytest.mark.parametrize("true_focal, pattern", [(840.0, (6.0, 12.0)), (1400.0, (3.0, 6.0)), (1800.0, (3.0, 6.0))])
def test_a_painted_road_without_verticals_gets_its_focal_length_from_its_broken_lines(true_focal, pattern):
    """A road seen from 8 m with 3.5 m lanes and broken lines, nothing upright in view: the vertical VP is
    missing, so the focal length is the 45-degree prior's 1159 px (off by 0.72-1.55x here). With the Czech
    standards given, its lane width (across the road, which no focal length moves) and its broken lines (along
    it) agree only at the true focal length: within 5% of it, and the camera height within 4%."""
    cam = PinholeCamera(960, 540, true_focal, 8.0, 14.0, 0.0, 0.5)
    img = _painted_road({-5.25: None, -1.75: pattern, 1.75: pattern, 5.25: None}, camera=cam)
    prior, _ = calibrate_clip(img, NO_ROAD_USERS, None)
    assert "prior" in prior.evidence["focal_source"]
    cal, _ = calibrate_clip(img, NO_ROAD_USERS, None, dash_patterns=CZECH)
    assert cal.evidence["focal_source"] == REFINED_SOURCE
    assert cal.camera.focal_px == pytest.approx(true_focal, rel=0.05)
    assert cal.camera.height_m == pytest.approx(8.0, rel=0.04)
    assert cal.evidence["focal_fit"]["from_focal_px"] == pytest.approx(prior.camera.focal_px)
    assert abs(np.log(cal.camera.focal_px / true_focal)) < 2 * cal.evidence["focal_rel_error"] < 0.3


def test_two_focal_lengths_that_fit_alike_are_left_open():
    """6 + 12 m lines read as 3 + 6 m ones agree with the lanes at a focal length about 2.4x shorter: seen at
    1800 px, both about 820 and 1930 px fit (from the 1159 px prior), so the prior's focal length is kept and
    calibration.json names the rivals, rather than a coin toss that can land 55% short."""
    cam = PinholeCamera(960, 540, 1800.0, 8.0, 14.0, 0.0, 0.5)
    img = _painted_road({-5.25: None, -1.75: (6.0, 12.0), 1.75: (6.0, 12.0), 5.25: None}, camera=cam)
    cal, _ = calibrate_clip(img, NO_ROAD_USERS, None, dash_patterns=CZECH)
    assert "prior" in cal.evidence["focal_source"] and len(cal.evidence["focal_fit_ambiguous"]) == 2
    assert "focal_fit_ambiguous" in cal.as_json()


@needs_data
@needs_models
def test_a_brnocompspeed_view_with_a_weak_vertical_vp():
    """BrnoCompSpeed session3_center as `topview camera screen.png` calibrates it (its own VP, no mask, the road
    users it detects): its few vertical edges give a focal length 17% short of the truth-fitted one (3663 px),
    and the surveyed pairs are 12.6% off; with the Czech standards its broken line and its one person disagree,
    the fit takes the focal length within 5% of the truth and the pairs within 6.5% (measured 3595 px, 5.4%;
    8.4% with the dashes but the zenith's focal length)."""
    from topview.detect.still import road_users_in_still
    from topview.io.manifest import parse_manifest

    session = DATA / "brnocompspeed" / "dataset" / "session3_center"
    frame = cv2.imread(str(session / "screen.png"))
    users = road_users_in_still(frame, parse_manifest({}))
    pairs = json.loads((session / "gt_data.json").read_text())["distanceMeasurement"]
    p1 = np.array([np.asarray(p["p1"], float)[:2] / p["p1"][2] for p in pairs])
    p2 = np.array([np.asarray(p["p2"], float)[:2] / p["p2"][2] for p in pairs])
    true = np.array([p["distance"] for p in pairs])
    plain, _ = calibrate_clip(frame, users, None)
    cal, _ = calibrate_clip(frame, users, None, dash_patterns=CZECH)
    assert plain.camera.focal_px < 0.88 * 3663
    assert cal.evidence["focal_source"] == REFINED_SOURCE
    assert cal.camera.focal_px == pytest.approx(3663, rel=0.05)
    measured = np.linalg.norm(cal.to_ground(p1) - cal.to_ground(p2), axis=1)
    assert np.mean(np.abs(measured - true) / true) < 0.065


def test_topview_camera_says_which_focal_length_it_used(tmp_path, capsys, caplog):
    """`topview camera STILL --lane-dashes ... --json`: on a road whose broken lines settle the focal length the
    JSON carries the fit (focal_source, focal_fit with where it started) and the refined focal length; where two
    focal lengths fit, it warns with both and keeps the prior's."""
    from topview.cli import main

    for true_focal, pattern, refined in ((1400.0, (3.0, 6.0), True), (1800.0, (6.0, 12.0), False)):
        cam = PinholeCamera(960, 540, true_focal, 8.0, 14.0, 0.0, 0.5)
        still = tmp_path / f"road_{true_focal:.0f}.png"
        cv2.imwrite(str(still), _painted_road({-5.25: None, -1.75: pattern, 1.75: pattern, 5.25: None}, camera=cam))
        caplog.clear()
        assert main(["camera", str(still), "--lane-dashes", "3,6", "6,12", "1.5,1.5", "--json"]) == 0
        out = json.loads(capsys.readouterr().out)
        warned = [r.getMessage() for r in caplog.records if "agree at two focal lengths" in r.getMessage()]
        if refined:
            assert out["focal_source"] == REFINED_SOURCE and out["focal_px"] == pytest.approx(true_focal, rel=0.05)
            assert "prior" in out["focal_fit"]["from_focal_source"] and not warned
        else:
            assert "prior" in out["focal_source"] and out["focal_fit_ambiguous"]
            assert len(warned) == 1 and f"{out['focal_px']:.0f} px" in warned[0]
