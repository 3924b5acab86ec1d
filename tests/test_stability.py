"""The focal length's stability under half a pixel of resampling: what calibration.json says and what it costs."""

import json

import cv2
import numpy as np
import pandas as pd
import pytest

from conftest import DATA, needs_data
from topview.camera.stability import RESAMPLINGS, UNSTABLE_RATIO, FocalStability

NONE = pd.DataFrame(columns=["frame", "track_id", "class", "x1", "y1", "x2", "y2"])


def test_ratio_confidence_and_description():
    s = FocalStability({"as calibrated": 1000.0, "a": 1100.0, "b": 2000.0}, {"as calibrated": 10.0, "a": 9.0,
                       "b": 5.0}, dict.fromkeys(("as calibrated", "a", "b"), "road VP and vertical VP"))
    assert s.ratio == pytest.approx(2.0) and not s.stable
    assert s.confidence_factor == pytest.approx(UNSTABLE_RATIO / 2.0)
    assert "unstable" in s.describe() and "2.00x" in s.describe()
    assert json.loads(json.dumps(s.as_json()))["focal_px"]["b"] == 2000.0
    steady = FocalStability({"as calibrated": 1000.0, "a": 1050.0}, {}, {})
    assert steady.stable and steady.confidence_factor == 1.0


def test_a_synthetic_view_is_stable_at_its_true_focal_length():
    """A synthetic street (posts, buildings, a painted road; seed 21): every resampled copy finds the zenith and
    the true focal length within 3%."""
    from topview.camera.select import calibrate_clip
    from topview.synth import make_scene
    from topview.synth.render import Renderer

    scene = make_scene(21, frames=1)
    states = np.stack([a.path.states()[0] for a in scene.agents])
    cam = scene.camera
    frame = cv2.resize(Renderer(scene).render(states).image_bgr, (cam.width, cam.height),
                       interpolation=cv2.INTER_AREA)
    cal, _ = calibrate_clip(frame, NONE, None, lens="off")
    stability = cal.as_json()["stability"]
    assert stability["stable"] and set(stability["focal_px"]) == {"as calibrated", *RESAMPLINGS}
    for name, f in stability["focal_px"].items():
        assert f == pytest.approx(cam.focal_px, rel=0.03), (name, f, cam.focal_px)


def _true_focal(session: str, width: int, height: int) -> float:
    from topview.camera.calibrate import focal_from_vps

    opt = json.loads((DATA / "brnocompspeed" / "results_camera_calibrations.json").read_text())[session]
    return focal_from_vps(opt["dubska_optimal_calib"]["vp1"], opt["dubska_optimal_calib"]["vp2"], width, height)


@needs_data
@pytest.mark.parametrize("session, stable", [("session1_center", True), ("session2_right", False)])
def test_brnocompspeed_views_say_how_far_their_focal_length_moves(session, stable):
    """session1_center's posts fix its zenith: the focal length stays within 5% (1874 px, the truth-fitted
    calibration's 1876). session2_right's few short verticals do not: one resampled copy finds 812 px against
    3231 as calibrated, and the calibration says so and is less confident for it."""
    from topview.camera.select import calibrate_clip

    frame = cv2.imread(str(DATA / "brnocompspeed" / "dataset" / session / "screen.png"))
    cal, _ = calibrate_clip(frame, NONE, None, lens="off")
    stability = cal.as_json()["stability"]
    assert stability["stable"] is stable, stability
    if stable:
        assert stability["focal_ratio"] < 1.05
        assert cal.camera.focal_px == pytest.approx(_true_focal(session, 1920, 1080), rel=0.05)
    else:
        assert stability["focal_ratio"] > 2 * UNSTABLE_RATIO
        # the metric calibration's own confidence is at most 0.9; the instability cuts it in proportion
        assert cal.confidence <= 0.9 * UNSTABLE_RATIO / stability["focal_ratio"] + 1e-9
    # and the spread over the copies is the focal length's stated error, so the along-road distances' (the lane
    # markings set the scale across the road, which keeps its own)
    record = cal.as_json()
    assert record["focal_rel_error"] >= np.log(stability["focal_ratio"]) / 2
    assert record["along_road_rel_error"] >= record["focal_rel_error"]
    assert record["across_road_rel_error"] == pytest.approx(record["scale_rel_error"])
    assert (record["along_road_rel_error"] < 0.1) is stable


def test_an_edge_free_frame_is_stable_on_the_prior_not_a_crash():
    from topview.camera.select import calibrate_clip

    frame = np.full((288, 352, 3), 120, np.uint8)
    cal, _ = calibrate_clip(frame, NONE, None, lens="off")
    stability = cal.as_json()["stability"]
    assert stability["stable"] and all("prior" in s for s in stability["focal_source"].values())


def test_the_recordings_camera_text_reads_any_mode():
    """The recording's ``calibration`` text: a metric camera with its stability, and a paper-mode one (no focal
    length, no height) without failing on the numbers it lacks."""
    from topview.outputs.rerun_log import calibration_markdown

    metric = {"mode": "metric", "focal_px": 812.4, "focal_source": "road VP and vertical VP", "camera_height_m": 7.25,
              "scale_source": "lane width 3.5 m | 2 gaps", "tilt_deg": 12.0, "roll_deg": -1.0, "confidence": 0.3,
              "stability": {"stable": False, "focal_ratio": 2.5, "focal_px": {"as calibrated": 812.4, "b": 2031.0}},
              "scale_rel_error": 0.07, "focal_rel_error": 0.46, "along_road_rel_error": 0.465,
              "across_road_rel_error": 0.07}
    text = calibration_markdown(metric)
    assert "812 px (road VP and vertical VP)" in text and "7.25 m" in text and "**unstable**" in text
    assert "46% along the road (and speeds), 7% across it" in text
    assert "2.50x" in text and "b 2031 px" in text
    assert all(line.count("|") == 3 for line in text.strip().splitlines())  # a "|" in a source does not split
    paper = calibration_markdown({"mode": "paper", "confidence": 0.5})
    assert "| mode | paper |" in paper and "- px" in paper and "resampling" not in paper
    assert "stated distance error" not in paper  # paper mode states none
