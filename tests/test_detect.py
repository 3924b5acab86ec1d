import hashlib
import os

import cv2
import numpy as np
import pytest

from conftest import CLIP_03601, DATA, GT_03601, needs_data, needs_models
from topview.classes import CLASS_ID, VEHICLE_CLASS_IDS
from topview.detect import make_detector
from topview.io.manifest import ModelFile
from topview.io.models import ModelNotFoundError, resolve_model
from topview.io.mot import read_mot
from topview.io.video import ClipReader
from topview.track.matching import iou_matrix


def first_frames(n):
    with ClipReader(CLIP_03601) as reader:
        return [f.image_bgr for f in reader.frames(max_frames=n)]


def recall_at_iou(dets, gt_boxes, iou=0.5):
    if not len(dets):
        return 0.0
    return float((iou_matrix(gt_boxes, dets.xyxy_px).max(1) >= iou).mean())


@needs_data
@needs_models
@pytest.mark.parametrize("model, big_recall, all_recall, top_precision", [
    # floors a little under what each model measured on these frames (0.8-1.0 / 0.73-0.87 / 0.55-1.0)
    ("yolox_nano", 1.0, 0.7, 0.9), ("yolov8n_int8", 0.8, 0.65, 0.9), ("fastestdet", 0.6, 0.7, 0.5)])
def test_detector_finds_annotated_vehicles(model, big_recall, all_recall, top_precision):
    """Boxes land where the annotators put vehicles (IoU >= 0.5), at the low score ByteTrack works with."""
    frames = first_frames(3)
    dets = make_detector(model, score_threshold=0.05).detect(frames, [0, 1, 2])
    gt = read_mot(GT_03601)
    for f in range(3):
        vehicles = dets.for_frame(f)
        vehicles = vehicles[np.isin(vehicles.class_id, VEHICLE_CLASS_IDS)]
        g = gt[gt["frame"] == f]
        boxes = g[["x1", "y1", "x2", "y2"]].to_numpy()
        big = g[(g["y2"] - g["y1"]) > 50][["x1", "y1", "x2", "y2"]].to_numpy()
        assert recall_at_iou(vehicles, big) >= big_recall, (model, f)
        assert recall_at_iou(vehicles, boxes) >= all_recall, (model, f)
        confident = vehicles[vehicles.score >= 0.5]
        assert len(confident) >= 2
        assert (iou_matrix(confident.xyxy_px, boxes).max(1) >= 0.5).mean() >= top_precision, (model, f)


@needs_data
@needs_models
def test_the_hand_counted_still_gets_its_cars_and_bus():
    """TfL's one hand-counted still (about 11 cars, 1 bus, 10 people): the default detector at the tracker's high
    score, which starts tracks and sets a still's calibration, counts its cars within 4 and finds the bus. People
    are not asserted: it finds 2 of about 10 there (pipelines/evaluate_still_counts.py)."""
    from topview.classes import ROAD_USER_CLASSES
    from topview.io.manifest import parse_manifest

    image = cv2.imread(str(DATA / "stills" / "test_detector_data" / "TfL_20200315_1300_00001.01251.jpg"))
    found = make_detector("yolox_nano").detect([image], [0])
    classes = np.asarray(ROAD_USER_CLASSES)[found.class_id[found.score >= parse_manifest({}).tracker.high_score]]
    assert abs((classes == "car").sum() - 11) <= 4 and (classes == "bus").sum() >= 1, classes


@needs_data
@needs_models
def test_batches_equal_single_frames_and_boxes_are_in_frame():
    frames = first_frames(4)
    det = make_detector("yolox_nano", score_threshold=0.2)
    batch = det.detect(frames, [10, 11, 12, 13])
    single = det.detect(frames[2:3], [12])
    np.testing.assert_allclose(batch.for_frame(12).xyxy_px, single.xyxy_px, atol=1e-3)
    assert set(np.unique(batch.frame)) <= {10, 11, 12, 13}
    assert (batch.xyxy_px[:, [0, 2]] <= 352).all() and (batch.xyxy_px[:, [1, 3]] <= 288).all()
    assert (batch.xyxy_px[:, 2] > batch.xyxy_px[:, 0]).all()
    assert set(np.unique(batch.class_id)) <= set(CLASS_ID.values())


@needs_data
@needs_models
def test_manifest_input_size_runs_yolox_at_that_size():
    """``detector.input_size`` reaches the detector. On BrnoCompSpeed session0_center's 1080p frame the 416 export
    finds 4 vehicles (score >= 0.3) and a 960 input 9: checked by eye, all 9 are vehicles (5 small far cars, a
    car, 3 parked vans and cars). Other model kinds refuse a size their fixed reshapes cannot run at."""
    import cv2

    from topview.io.manifest import parse_manifest

    image = cv2.imread(str(DATA / "brnocompspeed" / "dataset" / "session0_center" / "screen.png"))
    found = {}
    for size in (None, 960):
        det = make_detector("yolox_nano", parse_manifest({"detector": {"input_size": size}} if size else {}))
        assert det.export_hw == ((size, size) if size else (416, 416))
        dets = det.detect([image], [0])
        assert det.input_hw == det.export_hw  # the whole square unless detector.fit_input
        vehicles = dets[(dets.score >= 0.3) & np.isin(dets.class_id, VEHICLE_CLASS_IDS)]
        assert (vehicles.xyxy_px[:, [0, 2]] <= 1920).all() and (vehicles.xyxy_px[:, [1, 3]] <= 1080).all()
        found[size] = len(vehicles)
    assert found[960] >= 7 and found[960] > found[None], found
    with pytest.raises(ValueError, match="only supported for yolox"):
        make_detector("fastestdet", parse_manifest({"detector": {"input_size": 640}}))


@needs_data
@needs_models
def test_fit_input_runs_yolox_on_the_rows_a_frame_fills_with_the_same_boxes():
    """``detector.fit_input``: two JamCam frames side by side (704x288) fill 416x170 of the 416 export; run at
    416x256 (the frame and 64 rows of letterbox grey), their boxes are the whole square's and their scores about
    1.5% apart (measured 1.5% higher in the median). JamCam's own 352x288 keeps the whole square."""
    from topview.io.manifest import parse_manifest

    frames = first_frames(8)
    wide = [np.hstack([frames[i], frames[i + 1]]) for i in range(0, 8, 2)]
    fitted = make_detector("yolox_nano", parse_manifest({"detector": {"fit_input": True, "score_threshold": 0.1}}))
    square = make_detector("yolox_nano", score_threshold=0.1)
    a, b = fitted.detect(wide, list(range(4))), square.detect(wide, list(range(4)))
    assert fitted.input_hw == (256, 416) and square.input_hw == (416, 416)
    b = b[b.score >= 0.2]  # the square's confident boxes, against all the fitted one finds (a score may shift)
    assert len(b) > 30
    ious, ratios = [], []
    for f in range(4):
        m = iou_matrix(b.for_frame(f).xyxy_px, a.for_frame(f).xyxy_px)
        ious.append(m.max(1))
        ratios.append(a.for_frame(f).score[m.argmax(1)] / b.for_frame(f).score)
    ious, ratios = np.concatenate(ious), np.concatenate(ratios)
    assert (ious >= 0.9).mean() >= 0.95 and np.median(ious) >= 0.98, np.sort(ious)[:10]
    assert abs(np.median(ratios) - 1) < 0.03, ratios
    fitted.detect(frames[:1], [0])
    assert fitted.input_hw == (416, 416)


def test_missing_model_says_where_it_looked(tmp_path, monkeypatch):
    monkeypatch.setenv("TOPVIEW_MODELS", str(tmp_path))
    with pytest.raises(ModelNotFoundError) as err:
        resolve_model("yolox_nano")
    message = str(err.value)
    assert "yolox_nano_416x416.onnx" in message and str(tmp_path) in message and "TOPVIEW_MODELS" in message


def test_a_corrupt_copy_of_a_catalogued_model_is_not_used(tmp_path, monkeypatch):
    """A partial or corrupt copy (here the first kilobyte) fails its sha256: the next folder's good copy is
    taken, and with none, the error names the bad copy instead of each clip failing in onnxruntime."""
    bad, good = tmp_path / "bad", tmp_path / "good"
    bad.mkdir(), good.mkdir()
    payload = b"not the model" * 100
    (bad / "FastestDet.onnx").write_bytes(payload[:1000])
    models = {"m": ModelFile(file="FastestDet.onnx", kind="fastestdet", sha256=hashlib.sha256(payload).hexdigest())}
    monkeypatch.setenv("TOPVIEW_MODELS", str(bad))
    with pytest.raises(ModelNotFoundError, match=r"bad/FastestDet.onnx is not that file: its sha256 is"):
        resolve_model("m", models=models, allow_download=False)
    (good / "FastestDet.onnx").write_bytes(payload)
    monkeypatch.setenv("TOPVIEW_MODELS", os.pathsep.join([str(bad), str(good)]))
    assert resolve_model("m", models=models, allow_download=False)[0] == good / "FastestDet.onnx"


def test_unknown_model_name_lists_known_ones():
    with pytest.raises(ModelNotFoundError, match="known: .*yolox_nano"):
        resolve_model("yolo_mega")


@needs_data
def test_replay_detector_reads_mot_and_corrupts_reproducibly():
    clean = make_detector(f"replay:{GT_03601}")
    blank = [np.zeros((288, 352, 3), np.uint8)] * 2
    dets = clean.detect(blank, [0, 1])
    gt = read_mot(GT_03601)
    assert len(dets) == int((gt["frame"] < 2).sum())
    np.testing.assert_allclose(dets.for_frame(0).xyxy_px, gt[gt["frame"] == 0][["x1", "y1", "x2", "y2"]].to_numpy())
    # classes come from the sibling _attrs.csv (cars and buses on this clip)
    assert {CLASS_ID["car"], CLASS_ID["bus"]} & set(dets.class_id.tolist())
    a = make_detector(f"replay:{GT_03601}", miss_rate=0.3, box_noise=0.05, seed=3).detect(blank, [0, 1])
    b = make_detector(f"replay:{GT_03601}", miss_rate=0.3, box_noise=0.05, seed=3).detect(blank, [0, 1])
    np.testing.assert_array_equal(a.xyxy_px, b.xyxy_px)
    assert len(a) < len(dets)
