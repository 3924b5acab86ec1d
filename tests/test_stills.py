"""Several stills of one view pooled into one input (topview/camera/stills.py, `topview camera STILL --pool ...`)."""

from __future__ import annotations

import json
import re

import numpy as np
import pandas as pd
import pytest

from conftest import DATA, needs_data, needs_models
from topview.camera.stills import line_up, link_stayers, pool_stills, shifted, view_offset
from topview.cli import main

SERIES = DATA / "stills" / "time_series"
STILLS_08750 = [SERIES / f"TfL-images-20200501-{t}-00001.08750.jpg" for t in ("1330", "1340", "1350")]


def scene(seed: int = 0, size=(288, 352)) -> np.ndarray:
    """A textured view with straight edges (smoothed noise and a few lines)."""
    import cv2

    rng = np.random.default_rng(seed)
    img = cv2.GaussianBlur(rng.uniform(0, 255, size).astype(np.float32), (0, 0), 3)
    img = cv2.normalize(img, None, 30, 200, cv2.NORM_MINMAX).astype(np.uint8)
    for k in range(6):
        cv2.line(img, (20 + 50 * k, size[0] - 1), (176, 40), 255, 2)
    return cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)


def test_stills_are_lined_up_the_traffic_dropped_and_their_road_users_moved_onto_the_first():
    base = scene()
    offsets = [(0, 0), (2, -1), (-3, 2)]  # each still's scene against the first's
    cars = [(60, 200), (150, 220), (250, 180)]  # (x, y) of a 20 px "car" in the base view, one per still
    stills, users = [], []
    for k, ((dx, dy), (x, y)) in enumerate(zip(offsets, cars)):
        view = base.copy()
        view[y:y + 20, x:x + 20] = 255
        still = shifted(view, -dx, -dy)  # the camera's preset came back (dx, dy) px off
        stills.append(still)
        users.append(pd.DataFrame({"frame": [0], "t_s": [0.0], "track_id": [0], "class": ["car"],
                                   "x1": [x + dx], "y1": [y + dy], "x2": [x + dx + 20], "y2": [y + dy + 20],
                                   "score": [0.9]}))
    assert [view_offset(stills[0], s) for s in stills] == offsets
    background, tracks = pool_stills(stills, users)
    inner = np.s_[8:-8, 8:-8]  # away from the repeated border
    assert np.array_equal(background[inner], base[inner])  # every car was in one still of three: gone
    assert tracks[["x1", "y1"]].to_numpy().tolist() == [list(c) for c in cars]  # the first still's pixels
    assert tracks["track_id"].nunique() == 3 and tracks["frame"].nunique() == 3  # kept apart


def test_a_road_user_that_stayed_through_the_stills_is_one_track():
    box = {"t_s": 0.0, "score": 0.9, "y1": 100.0, "y2": 130.0}
    parked = dict(box, **{"class": "car", "x1": 40.0, "x2": 90.0})
    stills = [pd.DataFrame([parked, dict(box, **{"class": "car", "x1": 200.0 + 40 * k, "x2": 250.0 + 40 * k}),
                            dict(parked, **{"class": "person"})]).assign(frame=0, track_id=[0, 1, 2])
              for k in range(3)]
    stills[1].loc[0, ["x1", "x2"]] += 3  # the parked car's box, 3 px wider on one side: still the same car
    tracks = link_stayers(stills)
    assert len(tracks) == 9 and tracks["frame"].tolist() == [0, 0, 0, 1, 1, 1, 2, 2, 2]
    ids = tracks.groupby("class")["track_id"].agg(lambda v: sorted(set(v)))
    parked_ids = tracks.loc[tracks["x1"] < 100, "track_id"].groupby(tracks["class"]).nunique()
    assert parked_ids.to_dict() == {"car": 1, "person": 1}  # the same car and "person" through all three
    assert len(ids["car"]) == 4  # the parked car and three passing ones
    assert link_stayers([None, stills[0], None, stills[1]])["track_id"].nunique() == 6  # no still between: no link


def test_a_still_of_another_size_or_view_is_named():
    base = scene()
    kept, offsets, problems = line_up([base, base, base[:200], np.ascontiguousarray(scene(seed=5)[::-1])])
    assert kept == [0, 1] and offsets == [(0, 0), (0, 0)]
    assert "must share one view" in problems[2]
    assert "another view" in problems[3]  # turned away


def _road_users(record: dict) -> int:
    return sum(int(n) for n in re.findall(r"\((\d+) (?:people|vehicles):", record["scale_source"]))


@needs_data
@needs_models
def test_three_real_stills_of_one_view_pool_into_one_camera(tmp_path, capsys):
    from topview.vp.auto import ray_angle_deg

    alone = []
    for path in STILLS_08750:
        assert main(["camera", str(path), "--json"]) == 0
        alone.append(json.loads(capsys.readouterr().out))
    manifest = tmp_path / "m.yaml"
    manifest.write_text("cameras: []\n")
    assert main(["camera", str(STILLS_08750[0]), "--pool", *map(str, STILLS_08750[1:]), "--manifest", str(manifest),
                 "--camera", "00001.08750", "--save", "--json"]) == 0
    pooled = json.loads(capsys.readouterr().out)
    # the stills are 1-2 px apart: lined up, their median keeps the road's VP that the first still alone shows
    assert ray_angle_deg(pooled["vp"], alone[0]["vp"], 352, 288) < 2.0, (pooled["vp"], alone[0]["vp"])
    assert _road_users(pooled) > max(_road_users(a) for a in alone), pooled["scale_source"]
    assert 2.0 <= pooled["camera_height_m"] <= 30.0
    from topview.io.manifest import load_manifest

    saved = load_manifest(manifest).camera_table()["00001.08750"].calibration
    assert saved.pooled_stills == 3 and saved.pooled_clips is None
    assert (tmp_path / saved.view_signature).is_file()
    assert saved.camera_height_m == pytest.approx(pooled["camera_height_m"], abs=1e-4)


@needs_data
def test_a_clip_or_a_still_of_another_view_is_left_out_of_a_pool_and_named(tmp_path, capsys, caplog):
    clip = DATA / "jamcam_clips" / "00001.06592-clip3.mp4"
    other = SERIES / "TfL-images_20200502_0500_00001.06592.jpg"
    empty = tmp_path / "empty.jpg"
    empty.write_bytes(b"")
    assert main(["camera", str(STILLS_08750[0]), "--pool", str(clip), str(other), str(empty), str(STILLS_08750[1]),
                 str(STILLS_08750[2]), "--json"]) == 0
    captured = capsys.readouterr()
    pooled = json.loads(captured.out)["pooled"]
    assert pooled["inputs"] == 3 and set(pooled["left_out"]) == {str(clip), str(other), str(empty)}
    assert "pool clips with clips and stills with stills" in pooled["left_out"][str(clip)]
    assert "another view" in pooled["left_out"][str(other)] and "empty" in pooled["left_out"][str(empty)]
    assert all(f"--pool: {p} left out" in caplog.text for p in (clip, other, empty))
    assert main(["camera", str(clip), "--pool", str(STILLS_08750[0]), "--json"]) == 0  # a still among clips
    assert "pool clips with clips and stills with stills" in json.loads(capsys.readouterr().out)["warnings"][0]


def test_a_camera_saved_from_stills_is_used_by_a_clip_of_their_view(tmp_path, capsys):
    """Three frames of a synthetic clip as stills: pooled and saved, then `topview run` of the clip takes that
    camera (the view's signature, saved from the stills' background, matches the clip's)."""
    import cv2

    from topview.io.manifest import load_manifest
    from topview.io.video import ClipReader
    from topview.synth import GeoPose, make_scene, render_clip

    pose = GeoPose("90000.00302", "Synthetic: Strand", 51.5113, -0.1196, 80.0)

    clip = render_clip(make_scene(11, frames=60), tmp_path / "archive", pose)
    with ClipReader(clip.video) as reader:
        frames = [f.image_bgr for f in reader.frames() if f.index in (0, 30, 59)]
    stills = [tmp_path / f"still{k}.png" for k in range(3)]
    for path, image in zip(stills, frames):
        cv2.imwrite(str(path), image)
    manifest = tmp_path / "m.yaml"
    manifest.write_text(f'cameras:\n  - id: "{pose.camera_id}"\n    lat: {pose.lat}\n    lon: {pose.lon}\n'
                        'detector:\n  model: "replay:auto?noise=0.02&seed=2"\n')
    assert main(["camera", str(stills[0]), "--pool", str(stills[1]), str(stills[2]), "--manifest", str(manifest),
                 "--camera", pose.camera_id, "--save", "--json"]) == 0
    pooled = json.loads(capsys.readouterr().out)
    saved = load_manifest(manifest).camera_table()[pose.camera_id].calibration
    assert saved.pooled_stills == 3 and saved.focal_px == pytest.approx(pooled["focal_px"], abs=1e-3)
    assert main(["run", str(clip.video), "--manifest", str(manifest), "--out", str(tmp_path / "out"), "--max-frames",
                 "20", "--no-rerun"]) == 0
    record = json.loads(next((tmp_path / "out" / pose.camera_id).glob("*/calibration.json")).read_text())
    assert "saved in the manifest (pooled over 3 stills)" in record["scale_source"], record["scale_source"]
    assert record["focal_px"] == pytest.approx(saved.focal_px, rel=1e-3)


@needs_data
@needs_models
def test_the_stills_road_users_found_in_one_batch_are_those_found_one_at_a_time():
    from conftest import ROOT
    from topview.detect.still import road_users_in_still, road_users_in_stills
    from topview.io.images import read_image
    from topview.io.manifest import load_manifest

    manifest = load_manifest(ROOT / "data_manifest.yaml")
    images = [read_image(p) for p in STILLS_08750]
    together = road_users_in_stills(images, manifest)
    assert len(together) == 3 and sum(len(t) for t in together) > 10
    for image, found in zip(images, together):
        alone = road_users_in_still(image, manifest)
        assert found["class"].tolist() == alone["class"].tolist()
        np.testing.assert_allclose(found[["x1", "y1", "x2", "y2", "score"]], alone[["x1", "y1", "x2", "y2", "score"]],
                                   atol=1e-3)
