"""Broken lane lines as a scale along the road: painted roads of a known camera, and BrnoCompSpeed's surveyed pairs."""

import json

import cv2
import numpy as np
import pandas as pd
import pytest

from conftest import DATA, ROOT, needs_data, needs_models
from topview.camera.dashes import (broken_line_in_profile, dashed_lines, dashes_in_profile, height_from_dashes,
                                   pattern_duties)
from topview.camera.pinhole import PinholeCamera
from topview.camera.standards import ROAD_STANDARDS

CAM = PinholeCamera(960, 540, 900.0, 8.0, 14.0, 0.0, 0.5)
UNIT = PinholeCamera(960, 540, 900.0, 1.0, 14.0, 0.0, 0.5)
CZECH = [tuple(p) for p in ROAD_STANDARDS["CZ"].dashes_m]  # topview.camera.standards


def _painted_road(lines: dict[float, tuple[float, float] | None], camera=CAM, seed=0) -> np.ndarray:
    """A grey road with a noisy surface seen by ``camera``: white lines 0.15 m wide at the given lateral
    offsets (m), each broken as (line, gap) m or solid (None)."""
    rng = np.random.default_rng(seed)
    img = np.clip(rng.normal(90, 6, (camera.height, camera.width)), 0, 255).astype(np.uint8)
    for x, pattern in lines.items():
        line, gap = pattern or (400.0, 0.0)
        for y0 in np.arange(-1.3, 200, line + gap):  # dashes start off the phase of the frame's bottom edge
            ys = np.linspace(y0, y0 + line, 40)
            quad = np.vstack([np.column_stack([np.full(40, x - 0.075), ys]),
                              np.column_stack([np.full(40, x + 0.075), ys[::-1]])])
            px, depth = camera.project(np.column_stack([quad, np.zeros(len(quad))]))
            if (depth > 0.5).all():
                cv2.fillPoly(img, [np.round(px * 16).astype(np.int32)], 235, cv2.LINE_AA, shift=4)
    return cv2.cvtColor(cv2.GaussianBlur(img, (0, 0), 0.8), cv2.COLOR_GRAY2BGR)


def test_the_period_of_broken_lines_gives_the_camera_height():
    """A 3 + 6 m line and a 6 + 12 m line beside solid edge lines, seen from 8 m: both are found with their duty
    cycle (1/3) and periods 9 / 8 and 18 / 8 on the unit-height camera, and either gives the height within 3%."""
    img = _painted_road({-3.5: None, -1.75: (3.0, 6.0), 1.75: (6.0, 12.0), 3.5: None})
    vp = CAM.vanishing_point([0.0, 1.0, 0.0])
    found = dashed_lines(img, UNIT, vp, 0.0, pattern_duties(CZECH))
    assert len(found) == 2, found
    by_period = sorted(found, key=lambda d: d.period)
    assert by_period[0].period == pytest.approx(9 / 8, rel=0.03)
    assert by_period[1].period == pytest.approx(18 / 8, rel=0.03)
    assert all(abs(d.duty - 1 / 3) < 0.06 for d in found)
    h, pattern, n, _ = height_from_dashes(found, CZECH, near_height_m=9.5)
    assert h == pytest.approx(8.0, rel=0.03) and n == 2


def test_the_other_evidence_picks_between_patterns_of_one_duty_cycle():
    """3 + 6 and 6 + 12 m have one duty cycle: a 9 m period seen from 8 m is also an 18 m period seen from 16 m.
    The other size evidence decides; with none, or with evidence that fits no pattern, the dashes say nothing."""
    img = _painted_road({-1.75: (3.0, 6.0), 1.75: None})
    vp = CAM.vanishing_point([0.0, 1.0, 0.0])
    found = dashed_lines(img, UNIT, vp, 0.0, pattern_duties(CZECH))
    assert len(found) == 1
    assert height_from_dashes(found, CZECH, 7.0)[:2] == (pytest.approx(8.0, rel=0.03), (3.0, 6.0))
    assert height_from_dashes(found, CZECH, 15.0)[:2] == (pytest.approx(16.0, rel=0.03), (6.0, 12.0))
    assert height_from_dashes(found, CZECH, None) is None  # two patterns fit the duty cycle
    assert height_from_dashes(found, CZECH, 11.3) is None  # 1.41 x off both
    assert height_from_dashes(found, [(1.5, 1.5)], 8.0) is None  # a duty cycle of 1/2 is not this line's


def test_broken_lines_that_agree_outvote_the_other_evidence():
    """Seen from 8 m, a 1.5 + 1.5 m line (duty 1/2: one pattern) and a 3 + 6 m line (duty 1/3: also 6 + 12 m at
    16 m) agree on 8 m, so 8 m it is, even where the lane width says 13 m; one line alone defers to the other
    evidence as before."""
    from topview.camera.dashes import DashedLine

    half, third = DashedLine(0.2, 3.0 / 8, 0.5, 10), DashedLine(-0.2, 9.0 / 8, 1 / 3, 4)
    h, pattern, n, _ = height_from_dashes([half, third], CZECH, 13.0)
    assert h == pytest.approx(8.0, rel=1e-6) and n == 2 and pattern == (1.5, 1.5)
    assert height_from_dashes([third], CZECH, 13.0)[0] == pytest.approx(16.0)
    # two lines that agree on no height cannot both be right: the one nearer the other evidence wins
    wild = DashedLine(0.5, 9.0 / 12, 1 / 3, 4)  # 12 m or 24 m
    assert height_from_dashes([third, wild], CZECH, 13.0)[:3] == (pytest.approx(12.0), (3.0, 6.0), 1)
    assert height_from_dashes([third, wild], CZECH, 15.0)[:3] == (pytest.approx(16.0), (6.0, 12.0), 1)
    # the more patterns, the likelier a chance agreement: JamCam 07307's two lines under the UK's six standards
    # (2 + 7 m: 4.31 m; 2 + 4 m: 3.94 m) are 9% apart, not within 5%, and 20 vehicles there say 15.7 m
    uk = [(2, 4), (3, 6), (1, 5), (2, 7), (4, 2), (6, 3)]
    a, b = DashedLine(-0.68, 2.088, 0.208, 2), DashedLine(-1.09, 1.524, 0.354, 3)
    assert height_from_dashes([a, b], uk, 15.66) is None
    # each on its own nearest 5 m: 2 + 7 m (4.31 m) and 3 + 6 m (5.91 m); the nearer, 4.31 m, wins
    assert height_from_dashes([a, b], uk, 5.0)[:2] == (pytest.approx(9 / 2.088), (2.0, 7.0))
    # two lines that agree but over 2x off the other evidence: a chance agreement, not taken
    assert height_from_dashes([half, third], CZECH, 17.0)[0] == pytest.approx(16.0)


def test_solid_lines_and_an_unmarked_road_have_no_dashes():
    vp = CAM.vanishing_point([0.0, 1.0, 0.0])
    assert dashed_lines(_painted_road({-1.75: None, 1.75: None}), UNIT, vp, 0.0, pattern_duties(CZECH)) == []
    assert dashed_lines(_painted_road({}), UNIT, vp, 0.0, pattern_duties(CZECH)) == []


def test_a_dash_cut_by_the_end_of_the_view_is_not_whole():
    along = np.arange(0, 10, 0.01)
    contrast = np.where((along % 3) < 1, 100.0, 0.0)  # dashes at 0-1, 3-4, 6-7, 9-10
    contrast[along > 9.5] = np.nan  # the last one leaves the frame
    start, end = dashes_in_profile(along, contrast)
    assert np.allclose(start, [3, 6], atol=0.02) and np.allclose(end, [3.99, 6.99], atol=0.02)


def test_a_far_faint_dash_split_by_a_stain_is_one_whole_dash():
    """Far dashes are thinner and more blurred than near ones: on BrnoCompSpeed session3 their paint stands out
    half as much, and a stain splits one. Every dash here is found whole: the near ones (contrast 80), the far ones
    (35, under half the profile's brightest paint) and the one with a 2 cm gap of bare road in it."""
    along = np.arange(0, 9, 0.004)
    on = (along % 0.9) < 0.3  # a 0.3 + 0.6 pattern: dashes at 0-0.3, 0.9-1.2, ...
    contrast = np.where(on, np.where(along < 4.5, 80.0, 35.0), 8.0)
    contrast[(along > 5.5) & (along < 5.52)] = 8.0  # the stain, inside the dash at 5.4-5.7
    start, end = dashes_in_profile(along, contrast)
    expected = np.arange(0.9, 8.2, 0.9)  # the dash at 0 touches the profile's start: it may be cut, so not whole
    assert len(start) == len(expected), (start, end)
    assert np.allclose(start, expected, atol=0.01) and np.allclose(end - start, 0.3, atol=0.02)


def test_a_solid_line_with_worn_stretches_is_not_a_broken_line():
    """A solid line (contrast 110) worn through in four short places after every 0.8-long stretch reads as runs of
    0.8 with short runs between: the long runs alone would be a 1.5 + 1.5 m pattern (duty 1/2), but what lies
    between them is mostly paint, not road. A faint broken line with the same duty, its gaps half as bright as
    its dashes (BrnoCompSpeed session 3's worn paint), is one."""
    along = np.arange(0, 6.4, 0.004)
    phase = along % 1.6
    worn = np.zeros_like(along, bool)
    for d in (0.8, 1.05, 1.3, 1.55):  # 0.05-long bare patches, leaving 0.2-long runs between them
        worn |= (phase >= d) & (phase < d + 0.05)
    solid = np.where(worn, 10.0, 110.0)
    assert broken_line_in_profile(along, solid, [0.5]) is None
    faint = np.where(phase < 0.8, 40.0, 18.0)
    found = broken_line_in_profile(along, faint, [0.5])
    assert found is not None and found[0] == pytest.approx(1.6, abs=0.01) and found[1] == pytest.approx(0.5, abs=0.02)


@needs_data
def test_a_thin_fading_centre_line_is_found():
    """BrnoCompSpeed session3_left: its 3 + 6 m centre line is thin, and its far dashes stand out half as much as
    its near ones; it is found, and the surveyed pairs go from 10% off on the lane width alone to within 6%
    (measured 4.6%)."""
    errors, cal = _still_errors("session3_left")
    assert "lane dashes 3 + 6 m" in cal.evidence["scale_source"]
    assert errors["default"] > 0.09 and errors["czech"] < 0.06, errors


def _brno_pairs(session: str):
    gt = json.loads((DATA / "brnocompspeed" / "dataset" / session / "gt_data.json").read_text())
    pairs = gt["distanceMeasurement"]
    p1 = np.array([np.asarray(p["p1"], float)[:2] / p["p1"][2] for p in pairs])
    p2 = np.array([np.asarray(p["p2"], float)[:2] / p["p2"][2] for p in pairs])
    return p1, p2, np.array([p["distance"] for p in pairs])


def _still_errors(session: str):
    """Mean relative error of a BrnoCompSpeed session's surveyed pairs as the pipeline calibrates its still alone
    (no mask, no road users), with the defaults and with the Czech dash standards; and the latter calibration."""
    from topview.camera.select import calibrate_clip

    frame = cv2.imread(str(DATA / "brnocompspeed" / "dataset" / session / "screen.png"))
    none = pd.DataFrame(columns=["frame", "track_id", "class", "x1", "y1", "x2", "y2"])
    p1, p2, true = _brno_pairs(session)
    errors = {}
    for name, patterns in (("default", None), ("czech", CZECH)):
        cal, _ = calibrate_clip(frame, none, None, dash_patterns=patterns)
        measured = np.linalg.norm(cal.to_ground(p1) - cal.to_ground(p2), axis=1)
        errors[name] = float(np.mean(np.abs(measured - true) / true))
    return errors, cal


@needs_data
def test_a_roads_marking_standard_fixes_a_brnocompspeed_scale():
    """BrnoCompSpeed session2_right (no road users in its frame): the 3.5 m lane width alone puts the surveyed
    pairs 11% off on average; with the Czech broken-line standards given (geometry.lane_dashes_m) its motorway
    dashes (6 + 12 m) set the scale and the pairs come within 5%."""
    errors, cal = _still_errors("session2_right")
    assert "lane dashes 6 + 12 m" in cal.evidence["scale_source"]
    assert errors["default"] > 0.09 and errors["czech"] < 0.05, errors


@needs_data
def test_a_still_without_its_mask_is_scaled_by_the_lines_that_agree():
    """BrnoCompSpeed session0_left as the pipeline sees it (no mask, no road users): its lane width takes 3 of 5
    gaps and puts the pairs 66% off; with the Czech standards two of its broken lines agree on one height and the
    pairs come within 10% (measured 6.8%)."""
    errors, _ = _still_errors("session0_left")
    assert errors["default"] > 0.3 and errors["czech"] < 0.10, errors


def test_a_manifests_road_standards_fill_in_only_what_it_does_not_give():
    """geometry.road_standards names a country's marking standards: its broken lines and lane width where the
    manifest gives none of its own; a pattern list or a width given, even an empty list, is kept."""
    from topview.io.manifest import Geometry

    cz = Geometry(road_standards="cz")
    assert cz.road_standards == "CZ" and cz.lane_width_m == 3.75
    assert cz.lane_dashes_m == [(3.0, 6.0), (6.0, 12.0), (1.5, 1.5)]
    assert Geometry(road_standards="GB").lane_width_m is None  # towns' lanes are narrower than trunk roads'
    assert (3.0, 6.0) in Geometry(road_standards="GB").lane_dashes_m
    own = Geometry(road_standards="CZ", lane_dashes_m=[[3, 9]], lane_width_m=3.5)
    assert own.lane_dashes_m == [(3.0, 9.0)] and own.lane_width_m == 3.5
    assert Geometry(road_standards="CZ", lane_dashes_m=[]).lane_dashes_m == []


@needs_data
@needs_models
def test_camera_cli_reads_a_still_against_its_countrys_standards(capsys):
    """`topview camera STILL --road-standards CZ` on BrnoCompSpeed session2_right (no road users in its frame):
    the Czech motorway's 3.75 m lanes and its 6 + 12 m dashes set the scale, and the surveyed pairs come within 5%
    (11% from the 3.5 m default lane width alone, test_a_roads_marking_standard_fixes_a_brnocompspeed_scale)."""
    from topview.cli import main

    session = DATA / "brnocompspeed" / "dataset" / "session2_right"
    p1, p2, true = _brno_pairs("session2_right")
    points = [f"{x},{y}" for a, b in zip(p1, p2) for x, y in (a, b)]
    assert main(["camera", str(session / "screen.png"), "--json", "--manifest", str(ROOT / "data_manifest.yaml"),
                 "--road-standards", "cz", "--to-ground", *points]) == 0
    out = json.loads(capsys.readouterr().out)
    assert "lane width 3.75 m" in out["scale_source"] and "lane dashes" in out["scale_source"], out["scale_source"]
    ground = np.array(out["ground"], float).reshape(-1, 2, 2)
    err = np.abs(np.linalg.norm(ground[:, 0] - ground[:, 1], axis=1) / true - 1)
    assert err.mean() < 0.05, err


def test_the_manifest_refuses_dashes_in_the_wrong_unit():
    from topview.io.manifest import Geometry

    assert Geometry(lane_dashes_m=[[3, 6]]).lane_dashes_m == [(3.0, 6.0)]
    with pytest.raises(ValueError, match="not feet or centimetres"):
        Geometry(lane_dashes_m=[[300, 600]])


@needs_data
@needs_models
def test_camera_cli_takes_the_roads_dash_standard(capsys):
    """`topview camera STILL --lane-dashes ...` on BrnoCompSpeed session1_center: its broken lines set the scale
    and the surveyed pairs come within 4% (5.4% from its lane width alone, 3.0% measured with the dashes). With no
    mask the CLI also sees the far carriageway's 1.5 + 1.5 m edge line (top right) beside the motorway's 6 + 12 m
    centre line, so the label names the standard of whichever has more dash pairs."""
    from topview.cli import main

    session = DATA / "brnocompspeed" / "dataset" / "session1_center"
    p1, p2, true = _brno_pairs("session1_center")
    points = [f"{x},{y}" for a, b in zip(p1, p2) for x, y in (a, b)]
    assert main(["camera", str(session / "screen.png"), "--json", "--manifest", str(ROOT / "data_manifest.yaml"),
                 "--lane-dashes", "3,6", "6,12", "1.5,1.5", "--to-ground", *points]) == 0
    out = json.loads(capsys.readouterr().out)
    assert "lane dashes" in out["scale_source"] and "2 broken lines" in out["scale_source"]
    ground = np.array(out["ground"], float).reshape(-1, 2, 2)
    err = np.abs(np.linalg.norm(ground[:, 0] - ground[:, 1], axis=1) / true - 1)
    assert err.mean() < 0.04, err


@pytest.mark.parametrize("value, message", [(["300,600"], "not feet or centimetres"), (["3-6"], "LINE,GAP"),
                                            (["3,6,9"], "LINE,GAP")])
def test_camera_cli_refuses_a_dash_standard_it_cannot_read(value, message, capsys, tmp_path):
    from topview.cli import main

    assert main(["camera", str(tmp_path / "frame.png"), "--lane-dashes", *value, "--json"]) == 2
    err = capsys.readouterr().err
    assert "--lane-dashes" in err and message in err, err


def test_a_run_takes_the_manifests_dash_standard_into_its_calibration(tmp_path):
    """`run_clip` on a synthetic 704x576 clip whose lane lines are 3 + 6 m: with geometry.lane_dashes_m given,
    calibration.json lists the dashes among the scale's sources, their height within 4% of the true camera's
    (measured 1.7%); without it, they are not looked for."""
    import re

    from topview.io.manifest import load_manifest
    from topview.pipeline import run_clip
    from topview.synth import GeoPose, make_scene, render_clip

    pose = GeoPose("90000.00301", "Synthetic: Aldwych", 51.5128, -0.1175, 80.0)
    clip = render_clip(make_scene(503, frames=50, size=(704, 576)), tmp_path / "archive", pose)
    true_height = json.loads(clip.truth_json.read_text())["camera"]["height_m"]
    sources = {}
    for name, dashes in (("none", "[]"), ("given", "[[3, 6], [4, 5]]")):
        manifest = tmp_path / f"{name}.yaml"
        manifest.write_text(f'cameras:\n  - id: "{pose.camera_id}"\n    lat: {pose.lat}\n    lon: {pose.lon}\n'
                            f'clips:\n  archive_root: archive\ndetector:\n  model: "replay:auto?noise=0.02&seed=2"\n'
                            f"geometry:\n  lane_dashes_m: {dashes}\n")
        run_clip(clip.video, load_manifest(manifest), out_root=tmp_path / name)
        calibration = json.loads(next((tmp_path / name).rglob("calibration.json")).read_text())
        sources[name] = calibration["scale_source"]
    assert "lane dashes" not in sources["none"]
    found = re.search(r"lane dashes 3 \+ 6 m \(\d+ broken lines: ([\d.]+) \+-", sources["given"])
    assert found, sources["given"]
    assert float(found.group(1)) == pytest.approx(true_height, rel=0.04)


def test_a_lines_measured_error_grows_as_its_dashes_shrink_in_the_image():
    """One road, 3 + 6 m and 6 + 12 m lines, seen by one camera at 960 and at 352 px wide: the dashes'
    measured error (period_error) of the 3 + 6 m line is larger at 352 px (where the 6 + 12 m line's far dashes
    are too small to find), at 960 px larger than the 6 + 12 m line's, and each measured period lies within
    three of its stated errors (with the 2% a painted standard itself keeps) of the truth."""
    errors = {}
    for width, focal in ((960, 900.0), (352, 900.0 * 352 / 960)):
        height = round(540 * width / 960)
        cam = PinholeCamera(width, height, focal, 8.0, 14.0, 0.0, 0.5)
        unit = PinholeCamera(width, height, focal, 1.0, 14.0, 0.0, 0.5)
        img = _painted_road({-1.75: (3.0, 6.0), 1.75: (6.0, 12.0)}, camera=cam)
        found = dashed_lines(img, unit, cam.vanishing_point([0.0, 1.0, 0.0]), 0.0, pattern_duties(CZECH))
        assert len(found) == (2 if width == 960 else 1), (width, found)
        for d in found:
            true = (9.0 if d.period < 1.7 else 18.0) / 8.0
            assert d.period_error > 0
            assert abs(np.log(d.period / true)) < 3 * np.hypot(0.02, d.period_error), (width, d)
            errors[width, round(true * 8)] = d.period_error
    assert errors[352, 9] > 1.5 * errors[960, 9] and errors[960, 9] > errors[960, 18]
