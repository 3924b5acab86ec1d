import numpy as np
import pandas as pd
import pytest

from conftest import CLIP_03601, GT_03601, LABELLED, needs_data, needs_models
from topview.classes import CLASS_ID
from topview.evaluation.tracking import mot_metrics
from topview.io.mot import read_mot
from topview.io.video import ClipReader
from topview.track import make_tracker
from topview.track.base import interpolate_gaps
from topview.types import Detections

GT_07355 = LABELLED / "mot_gt" / "2019-06-28_13-02-51.477310_00001.07355.txt"
CLIP_07355 = LABELLED / "videos" / "2019-06-28_13-02-51.477310_00001.07355.mp4"
N_FRAMES = 80


def gt_as_detections(gt: pd.DataFrame, rng: np.random.Generator, drop_frames: set[int], miss_rate: float):
    keep = ~gt["frame"].isin(drop_frames) & (rng.random(len(gt)) >= miss_rate)
    g = gt[keep]
    return Detections(g["frame"], g[["x1", "y1", "x2", "y2"]].to_numpy(), np.full(len(g), 0.9),
                      np.full(len(g), CLASS_ID["car"]))


def run(tracker, dets, frames):
    for f, image in enumerate(frames):
        tracker.update(dets.for_frame(f), f, image)
    return tracker.result(25.0)


@needs_data
@needs_models
@pytest.mark.parametrize("name", ["bytetrack", "deepsort"])
@pytest.mark.parametrize("clip, gt_path", [(CLIP_03601, GT_03601), (CLIP_07355, GT_07355)], ids=["03601", "07355"])
def test_ids_survive_dropped_frames(name, clip, gt_path):
    """Ground-truth boxes replayed with whole frames dropped and 10% of boxes missing: ids must hold."""
    with ClipReader(clip) as reader:
        frames = [f.image_bgr for f in reader.frames(max_frames=N_FRAMES)]
    gt = read_mot(gt_path)
    gt = gt[gt["frame"] < N_FRAMES]
    dropped = {7, 14, 21, 30, 31, 32, 33, 34, 50, 60, 61}
    dets = gt_as_detections(gt, np.random.default_rng(0), dropped, miss_rate=0.1)
    tracks = run(make_tracker(name), dets, frames)
    m = mot_metrics(gt, tracks, N_FRAMES)
    assert m["IDF1"] > 0.9, m
    assert m["IDSW"] <= 3, m


@needs_data
def test_lifecycle_invariants():
    gt = read_mot(GT_03601)
    gt = gt[gt["frame"] < N_FRAMES]
    rng = np.random.default_rng(1)
    dets = gt_as_detections(gt, rng, {10, 11, 12}, 0.2)
    # spurious one-frame boxes must never become tracks
    junk_frames = np.arange(5, N_FRAMES, 9)  # after frame 0, whose boxes are confirmed at once
    junk = Detections(junk_frames, np.array([[5, 5, 25, 25]]) + (np.arange(len(junk_frames))[:, None] * 30) % 300,
                      np.full(len(junk_frames), 0.9), np.full(len(junk_frames), CLASS_ID["truck"]))
    tracks = run(make_tracker("bytetrack"), Detections.concatenate([dets, junk]), [None] * N_FRAMES)
    assert not tracks.duplicated(["frame", "track_id"]).any()
    ids = np.sort(tracks["track_id"].unique())
    np.testing.assert_array_equal(ids, np.arange(1, len(ids) + 1))
    assert (tracks.groupby("track_id")["class"].nunique() == 1).all()
    assert tracks["class"].eq("car").all()  # the truck junk never made a track
    # the dropped frames 10-12 are filled by interpolation, not left as holes
    filled = tracks[tracks["frame"].between(10, 12)]
    assert len(filled) and filled["interpolated"].all()
    assert tracks["t_s"].equals(tracks["frame"] / 25.0)


def test_class_is_decided_over_the_track():
    tracker = make_tracker("bytetrack")
    box = np.array([[100, 100, 140, 130]], float)
    for f in range(10):
        cls = CLASS_ID["truck"] if f in (3, 7) else CLASS_ID["car"]
        tracker.update(Detections([f], box + f, [0.9], [cls]), f)
    tracks = tracker.result(25.0)
    assert tracks["track_id"].nunique() == 1 and len(tracks) == 10
    assert (tracks["class"] == "car").all()


def test_interpolation_is_linear_and_bounded():
    table = pd.DataFrame({"frame": [0, 4, 30], "uid": [1, 1, 1], "score": [0.9, 0.5, 0.9], "class_id": [2, 2, 2],
                          "x1": [0.0, 40.0, 0], "y1": [0.0, 0, 0], "x2": [10.0, 50, 10], "y2": [10.0, 10, 10]})
    out = interpolate_gaps(table, max_gap=10).sort_values("frame")
    assert out["frame"].tolist() == [0, 1, 2, 3, 4, 30]  # gap of 26 > 10 stays open
    np.testing.assert_allclose(out["x1"].iloc[:5], [0, 10, 20, 30, 40])
    assert out["interpolated"].tolist() == [False, True, True, True, False, False]
    assert (out[out["interpolated"]]["score"] == 0.5).all()


def test_unknown_tracker_lists_choices():
    with pytest.raises(ValueError, match="bytetrack, deepsort"):
        make_tracker("sort")


def test_a_class_score_scale_lets_low_scoring_people_start_tracks_and_leaves_other_classes_alone():
    """People score lower than vehicles at JamCam's size: a person seen at 0.25 for 20 frames (under the 0.4 a
    new track needs and the 0.3 of the first stage) makes no track by default; with {person: 0.5} it counts as a
    0.5 box and is tracked, while a car at 0.25 still is not."""
    frames = np.arange(20)
    person = np.array([[100, 100, 110, 130]], float) + frames[:, None, None] * [1, 0, 1, 0]
    car = np.array([[200, 100, 240, 130]], float) + frames[:, None, None] * [2, 0, 2, 0]
    dets = Detections(np.repeat(frames, 2), np.concatenate([person, car], axis=1).reshape(-1, 4),
                      np.full(40, 0.25), np.tile([CLASS_ID["person"], CLASS_ID["car"]], 20))

    def tracked(**settings):
        return run(make_tracker("bytetrack", **settings), dets, [None] * len(frames))

    assert tracked().empty
    scaled = tracked(class_score_scale={"person": 0.5})
    assert set(scaled["class"]) == {"person"} and scaled["track_id"].nunique() == 1 and len(scaled) >= 18
    with pytest.raises(ValueError, match="pedestrian"):
        make_tracker("bytetrack", class_score_scale={"pedestrian": 0.5})


def test_a_second_box_on_a_tracked_person_starts_no_track_by_default():
    """A detector's second, partial box on a person (here the upper two thirds, seen from frame 5 on) becomes a
    second person track only with the rule off (seed_inside_max {}): two tracks on one person pair that person
    with itself in the 2-metre counts. A person beside it, and a car's second box, still start tracks."""
    frames = np.arange(30)
    step = frames[:, None] * [1, 0, 1, 0]
    person = np.array([100, 100, 110, 130], float) + step
    partial = np.array([100, 100, 110, 120], float) + step  # 2/3 of the person's box, all of it inside
    beside = np.array([130, 100, 140, 130], float) + step
    car, car_part = np.array([200, 100, 240, 130], float) + step, np.array([200, 100, 225, 130], float) + step
    later = frames >= 5
    boxes = [person, partial[later], beside[later], car, car_part[later]]
    classes = ["person", "person", "person", "car", "car"]
    dets = Detections(np.concatenate([frames, frames[later], frames[later], frames, frames[later]]),
                      np.concatenate(boxes), np.full(sum(len(b) for b in boxes), 0.9),
                      np.concatenate([np.full(len(b), CLASS_ID[c]) for b, c in zip(boxes, classes)]))

    def tracks_per_class(**settings):
        return run(make_tracker("bytetrack", **settings), dets, [None] * len(frames)).groupby("class")[
            "track_id"].nunique().to_dict()

    assert tracks_per_class() == {"person": 2, "car": 2}  # the person and the one beside it; both car boxes
    assert tracks_per_class(seed_inside_max={}) == {"person": 3, "car": 2}


def _walker(frames: np.ndarray, start: tuple, step: tuple, scores: np.ndarray, cls: str = "person") -> Detections:
    box = np.array(start, float) + frames[:, None] * np.array(step, float)
    return Detections(frames, box, scores, np.full(len(frames), CLASS_ID[cls]))


def _concat(*dets: Detections) -> Detections:
    return Detections(*(np.concatenate([getattr(d, k) for d in dets]) for k in ("frame", "xyxy_px", "score",
                                                                                  "class_id")))


def test_extension_follows_a_track_back_before_its_seed_and_on_after_it_was_lost():
    """Offline, the tracker may look back: a person seen at 0.1 for 15 frames and only then at 0.8 is tracked from
    frame 15 by ByteTrack, from frame 0 with the extension. A car lost for a frame and then seen only at 0.1 (which
    a lost track cannot take) is followed on. Boxes of another class, or where the road user is not, stay free."""
    frames = np.arange(30)
    scores = np.where(frames < 15, 0.1, 0.8)
    person = _walker(frames, (100, 100, 110, 130), (3, 0, 3, 0), scores)
    car_frames = np.setdiff1d(frames, [15])
    car = _walker(car_frames, (200, 150, 240, 180), (6, 0, 6, 0), np.where(car_frames < 15, 0.8, 0.1), "car")
    # a low bicycle box on the person's early path and a low person box far from anyone
    noise = _concat(_walker(frames[:10], (100, 100, 110, 130), (3, 0, 3, 0), np.full(10, 0.1), "bicycle"),
                    _walker(frames[:10], (20, 20, 30, 50), (0, 0, 0, 0), np.full(10, 0.1)))
    dets = _concat(person, car, noise)

    def spans(**settings):
        t = run(make_tracker("bytetrack", **settings), dets, [None] * len(frames))
        return {c: (g["frame"].min(), g["frame"].max(), g["track_id"].nunique()) for c, g in t.groupby("class")}

    assert spans() == {"person": (15, 29, 1), "car": (0, 14, 1)}
    assert spans(extend_tracks=True) == {"person": (0, 29, 1), "car": (0, 29, 1)}  # frame 15 interpolated


def test_extension_leaves_a_track_that_did_not_move():
    """A sign boxed as a car, 0.8 for frames 20-29 and 0.2 before: extended, a static false track would run the
    whole clip; it is left as the tracker made it, while a moving car beside it is followed back."""
    frames = np.arange(30)
    scores = np.where(frames < 20, 0.2, 0.8)
    sign = _walker(frames, (100, 100, 112, 112), (0, 0, 0, 0), scores, "car")
    moving = _walker(frames, (150, 150, 180, 170), (4, 0, 4, 0), scores, "car")
    t = run(make_tracker("bytetrack", extend_tracks=True), _concat(sign, moving), [None] * len(frames))
    first = t.groupby("track_id")["frame"].min().sort_values().tolist()
    assert first == [0, 20]  # the moving car from frame 0, the sign still from 20


def test_extension_moves_the_box_with_the_track():
    """A car crossing at 8 px a frame, 0.1 for its first 10 frames: a box left where the track began would lose
    it after a frame or two (IoU under 0.5); moved by the track's velocity, it is followed to the first frame."""
    frames = np.arange(25)
    car = _walker(frames, (40, 150, 70, 170), (8, 0, 8, 0), np.where(frames < 10, 0.1, 0.9), "car")
    t = run(make_tracker("bytetrack", extend_tracks=True), car, [None] * len(frames))
    assert t["frame"].min() == 0 and t["track_id"].nunique() == 1 and len(t) == 25
