import numpy as np
import pandas as pd
import pytest

from conftest import needs_data, needs_models
from topview.evaluation.detection import average_precision
from topview.evaluation.tracking import combine, mot_metrics


def boxes(n, frames):
    rows = [(f, i + 1, 10.0 + 40 * i + f, 10.0, 40.0 + 40 * i + f, 40.0) for f in range(frames) for i in range(n)]
    return pd.DataFrame(rows, columns=["frame", "track_id", "x1", "y1", "x2", "y2"])


def test_ap_perfect_and_ranked():
    gt = np.array([[0, 0, 10, 10], [20, 20, 30, 30]], float)
    assert average_precision([0, 0], gt, [0, 0], gt, [0.9, 0.8])["ap"] == pytest.approx(1.0)
    # one false positive ranked first: precision 1/2 at recall .5, 2/3 at recall 1 -> AP = .5*.667+.5*.667
    dets = np.vstack([[100, 100, 110, 110], gt])
    r = average_precision([0, 0], gt, [0, 0, 0], dets, [0.95, 0.9, 0.8])
    assert r["ap"] == pytest.approx(2 / 3, abs=1e-6) and r["recall"] == 1.0
    # a duplicate counts once
    r = average_precision([0], gt[:1], [0, 0], np.vstack([gt[:1], gt[:1]]), [0.9, 0.8])
    assert r["tp"] == 1 and r["ap"] == pytest.approx(1.0)


def test_mot_metrics_perfect_then_swapped():
    gt = boxes(3, 20)
    perfect = mot_metrics(gt, gt, 20)
    assert perfect["MOTA"] == pytest.approx(1) and perfect["IDF1"] == pytest.approx(1)
    assert perfect["HOTA"] == pytest.approx(1) and perfect["IDSW"] == 0
    swapped = gt.copy()
    late = swapped["frame"] >= 10
    swapped.loc[late, "track_id"] = swapped.loc[late, "track_id"].map({1: 2, 2: 1, 3: 3})
    m = mot_metrics(gt, swapped, 20)
    assert m["IDSW"] == 2 and m["IDF1"] < 0.8 and m["MOTA"] == pytest.approx(1 - 2 / 60)
    half = gt[gt["frame"] < 10]
    c = combine([mot_metrics(gt, gt, 20)["raw"], mot_metrics(gt, half, 20)["raw"]])
    assert c["MOTA"] == pytest.approx(1 - 30 / 120)  # pooled counts, not a mean of ratios


def test_box_matching_is_one_to_one_by_best_iou():
    from topview.evaluation.stationary import flag_agreement, match_boxes

    truth = pd.DataFrame({"frame": [0, 0, 1], "gt_id": [1, 2, 1], "x1": [0.0, 100.0, 0.0], "y1": 0.0,
                          "x2": [10.0, 110.0, 10.0], "y2": 10.0, "stopped": [True, False, True]})
    ours = pd.DataFrame({"frame": [0, 0, 0, 1, 2], "track_id": [7, 8, 9, 7, 7],
                         "x1": [1.0, 0.0, 100.0, 50.0, 0.0], "y1": 0.0, "x2": [11.0, 10.0, 110.0, 60.0, 10.0],
                         "y2": 10.0, "stationary": [False, True, False, True, True]})
    m = match_boxes(ours, truth)
    # frame 0: track 8 overlaps gt 1 exactly (IoU 1), track 7 only 0.82, so 7 is left; track 9 is gt 2;
    # frame 1: no overlap; frame 2: no truth
    assert sorted(zip(m["frame"], m["track_id"], m["gt_id"])) == [(0, 8, 1), (0, 9, 2)]
    a = flag_agreement(m["stopped"], m["stationary"])
    assert (a["tp"], a["fp"], a["fn"], a["tn"]) == (1, 0, 0, 1) and a["f1"] == 1.0 and a["accuracy"] == 1.0
    b = flag_agreement([True, False, False, False], [False, True, False, False])
    assert b["f1"] == 0.0 and b["accuracy"] == 0.5 and b["majority_accuracy"] == 0.75


def test_threshold_sweep_and_leave_one_clip_out():
    from topview.evaluation.stationary import leave_one_clip_out, threshold_sweep

    # clip a: stopped boxes crawl at 0.8 m/s, clip b: at 0.3 m/s; moving ones at 3 m/s; one unknown speed
    pairs = pd.DataFrame({"clip": list("aaaabbbb"), "stopped": [True, True, False, False] * 2,
                          "speed_mps": [0.8, 0.8, 3.0, np.nan, 0.3, 0.3, 3.0, 3.0]})
    sweep = threshold_sweep(pairs, [0.5, 1.0, 5.0])
    assert sweep.loc[0.5, ("a", "f1")] == 0.0 and sweep.loc[0.5, ("b", "f1")] == 1.0
    assert sweep.loc[1.0, ("all", "f1")] == 1.0 and sweep.loc[1.0, ("all", "accuracy")] == 1.0
    assert sweep.loc[5.0, ("a", "accuracy")] == 0.75  # the unknown speed counts as moving
    loo = leave_one_clip_out(sweep)
    # b alone scores 1.0 at 0.5 and 1.0 (the first best, 0.5, is picked), which fails a's crawlers
    assert loo.loc["a", "threshold_mps"] == 0.5 and loo.loc["a", "f1_held_out"] == 0.0
    assert loo.loc["b", "threshold_mps"] == 1.0 and loo.loc["b", "f1_held_out"] == 1.0


def test_people_scoring_matches_one_to_one_and_bounds_precision_with_the_unknown_boxes():
    """Two judged people, one non-person and one unsure candidate; our boxes find one person twice (the second
    box can only take one candidate), the non-person, and one box on nothing judged."""
    from conftest import pipeline_module

    ep = pipeline_module("evaluate_people")
    judged = pd.DataFrame({"x1": [0, 50, 100, 150], "y1": [0, 0, 0, 0], "x2": [10, 60, 110, 160],
                           "y2": [30, 30, 30, 30], "label": ["person", "person", "not_person", "unsure"]})
    ours = pd.DataFrame({"x1": [0, 1, 100, 300], "y1": [0, 2, 0, 0], "x2": [10, 10, 110, 310], "y2": [30, 28, 30, 30]})
    row = ep.score_frame(ours, judged)
    assert row == {"people": 2, "found": 1, "unsure": 1, "unsure_found": 0, "not_people_found": 1,
                   "unjudged_boxes": 2, "overlapping": 2}
    s = ep.summary(pd.DataFrame([row | {"without_a_box": 2}])).iloc[0]
    assert s["recall of the judged"] == 0.5 and s["recall with the unboxed"] == 0.25
    # 4 boxes: 1 on a person, 1 on a non-person, 2 on nothing judged
    assert s["precision (unknown boxes wrong)"] == 0.25 and s["precision (unknown boxes right)"] == 0.75


@needs_data
def test_the_judged_people_lie_on_frames_of_their_clips():
    """The committed judgements name clips of ../shared/data, frames those clips have, and boxes inside them."""
    import cv2

    from conftest import DATA, pipeline_module

    ep = pipeline_module("evaluate_people")
    judged, frames = pd.read_csv(ep.JUDGED), pd.read_csv(ep.FRAMES)
    assert set(judged["label"]) == {"person", "not_person", "unsure", "second_box"}
    assert set(map(tuple, judged[["clip", "frame"]].drop_duplicates().to_numpy())) == \
        set(map(tuple, frames[["clip", "frame"]].to_numpy()))
    for clip, boxes in judged.groupby("clip"):
        cap = cv2.VideoCapture(str(DATA / clip))
        w, h, n = (cap.get(p) for p in (cv2.CAP_PROP_FRAME_WIDTH, cv2.CAP_PROP_FRAME_HEIGHT, cv2.CAP_PROP_FRAME_COUNT))
        assert (boxes["frame"] < n).all(), clip
        assert ((boxes["x1"] >= -1) & (boxes["x2"] <= w + 1) & (boxes["y1"] >= -1) & (boxes["y2"] <= h + 1)).all()
        assert ((boxes["x2"] > boxes["x1"]) & (boxes["y2"] > boxes["y1"])).all()


def test_size_agreement_measures_the_pipelines_heights_and_true_sizes_agree(tmp_path):
    """``pipelines/evaluate_size_agreement.py`` refits a run's road users under its saved camera: at the clip's own
    focal length it must give the people's and the vehicles' heights that the pipeline's calibration used (its
    ``scale_source``), and on a synthetic street, whose road users have the sizes the fits assume, the two agree
    (0.96-0.99 on the seeds tried; on the real night 0.52-1.59, median 1.34)."""
    import json
    import re
    from datetime import datetime, timezone

    from conftest import pipeline_module
    from topview.cli import main
    from topview.synth import GeoPose, make_scene, render_clip

    esa = pipeline_module("evaluate_size_agreement")
    clip = render_clip(make_scene(33, frames=100), tmp_path / "archive",
                       GeoPose("90000.00031", "Synthetic: Whitehall", 51.5040, -0.1265, 10.0),
                       datetime(2026, 6, 1, 9, 15, tzinfo=timezone.utc))
    runs = tmp_path / "runs"
    assert main(["run", str(clip.video), "--detector", "replay:auto?noise=0.02&seed=2", "--out", str(runs),
                 "--no-rerun", "-q"]) == 0
    table = esa.nightly_runs(runs)
    assert len(table) == 1
    row = table.iloc[0]
    source = json.loads(next(runs.glob("*/*/calibration.json")).read_text())["scale_source"]
    people = float(re.search(r"pedestrian height \((\d+) people: ([\d.]+)", source).group(2))
    vehicles = float(re.search(r"vehicle sizes \((\d+) vehicles: ([\d.]+)", source).group(2))
    assert row["h people (m)"] == pytest.approx(people, abs=0.006)
    assert row["h vehicles (m)"] == pytest.approx(vehicles, abs=0.006)
    assert 0.85 < row["vehicles/people at 1f"] < 1.15
    ratios = row.filter(like="vehicles/people").to_numpy(float)
    assert np.isfinite(ratios).all() and len(ratios) == len(esa.FOCAL_FACTORS)


@needs_data
@needs_models
def test_yolox_vehicle_boxes_match_the_annotators_in_size():
    """On the labelled JamCam clips YOLOX's vehicle boxes are as large as the annotators' (measured 0.97 / 1.00x as
    wide, 1.00 / 0.96x as tall in the median) and give the camera heights the annotated boxes give within 4%
    (15.50 / 11.87 m against 15.38 / 11.45 m): the vehicles' disagreement with the people on the real night is not
    the detector's."""
    from conftest import LABELLED, ROOT, pipeline_module

    table = pipeline_module("evaluate_size_agreement").labelled_clips(LABELLED, ROOT / "data_manifest.yaml")
    assert len(table) == 2 and (table["matched boxes"] > 1000).all()
    for side in ("width", "height"):
        assert table[f"{side} ours/annotated"].between(0.93, 1.05).all(), table
    ratio = table["camera height from ours (m)"] / table["camera height from annotated (m)"]
    assert ratio.between(0.94, 1.08).all(), table


@needs_data
@needs_models
def test_brnocompspeed_truth_fitted_cameras_measure_the_class_sizes_bias():
    """Check 3 of ``pipelines/evaluate_size_agreement.py``: the cameras built from the published truth-fitted VPs
    reproduce every session's surveyed distances (the median pair within 0.3-2.2%, as the published fit's own 1.6%
    mean; a wrong horizon sign or focal length would put them tens of percent off), and under them the stills' vehicles read the camera higher than it is
    (1.15x in the median of 18, the cuboid being larger than Czech cars' boxes), the people about right (0.93-1.01
    on three of four); and so they do on the stills resampled to JamCam's 352 px (1.13x of 15; 0.91-1.03 of 3)."""
    from conftest import DATA, ROOT, pipeline_module

    esa = pipeline_module("evaluate_size_agreement")
    for width in (None, esa.JAMCAM_WIDTH):  # JamCam's 352 px too: its people are 21-31 px tall, as London's
        users = esa.brno_truth(esa.brno_sessions(DATA / "brnocompspeed", ROOT / "data_manifest.yaml", width=width))
        assert (users["shape_err"] < 0.04).all(), users.groupby("session")["shape_err"].first()
        vehicles = users.loc[users["class"] == "vehicle", "ratio"]
        assert len(vehicles) >= 12 and users["session"].nunique() >= 8, width
        assert 1.03 < vehicles.median() < 1.3, (width, vehicles.describe())
        people = users.loc[users["class"] == "person", "ratio"]
        assert len(people) >= 3 and 0.85 < people.median() < 1.15, (width, people.describe())


@needs_data
@needs_models
def test_the_reports_vehicle_counts_match_the_annotated_tracks():
    """``pipelines/evaluate_counts.py``: the day report's vehicles per clip, after detection, tracking and the
    analytics' cleaning, against the tracks the annotators drew (20 against 23 on 03601, 20 against 18 on 07355,
    2026-12-25). A tracker that broke every road user into two tracks, or missed half, would fail."""
    from conftest import LABELLED, ROOT, pipeline_module

    table = pipeline_module("evaluate_counts").evaluate(LABELLED, ROOT / "data_manifest.yaml")
    vehicles = table[table["class"] == "vehicles"].set_index("clip")
    assert set(vehicles.index) == {"00001.03601", "00001.07355"}
    assert vehicles["annotated"].to_dict() == {"00001.03601": 23, "00001.07355": 18}  # the labels' own count
    assert vehicles["counted_over_annotated"].between(0.75, 1.3).all(), vehicles
    cars = table[table["class"] == "car"].set_index("clip")
    assert (cars["counted"] >= 0.8 * cars["annotated"]).all(), cars  # most are cars (vans among them)


def test_still_pooling_evaluation_places_road_users_of_one_synthetic_scene():
    """pipelines/evaluate_still_pooling.py, check 1, on one short scene: every calibration it compares is scored
    against the truth, and nine stills pooled place the clip's road users about as well as the clip's own camera
    (on seed 500, 0.22 m against 0.36 m over 200 frames)."""
    from conftest import pipeline_module

    df, summary = pipeline_module("evaluate_still_pooling").synthetic(seeds=1, frames=60)
    assert set(summary.index) == {"1 still", "3 stills pooled", "9 stills pooled", "the clip (background and tracks)"}
    assert df.groupby("calibration").size().to_dict() == {"1 still": 9, "3 stills pooled": 3, "9 stills pooled": 1,
                                                          "the clip (background and tracks)": 1}
    clip = summary.loc["the clip (background and tracks)", "median_error_within_40m"]
    pooled = summary.loc["9 stills pooled", "median_error_within_40m"]
    assert pooled < 1.0 and pooled < 2 * clip + 0.3, summary
    assert summary.loc["9 stills pooled", "height_log_error"] < 0.1  # within 10% of the true camera height
