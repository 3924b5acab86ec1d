"""``topview calibrate``: the preview follows z and x; --save writes the manifest and keeps its comments."""

from __future__ import annotations

import json

import numpy as np
import pytest

from topview.cli import main
from topview.io.manifest import load_manifest
from topview.synth import GeoPose, make_scene, render_clip

POSE = GeoPose("90000.00301", "Synthetic: Aldwych", 51.5128, -0.1175, 80.0)
MANIFEST = f"""# a hand-kept manifest: these comments must survive a save
cameras:
  - id: "90000.00399"   # another camera, untouched by the save
    lat: 51.5
    lon: -0.12
  - id: "{POSE.camera_id}"
    name: "{POSE.name}"
    lat: {POSE.lat}
    lon: {POSE.lon}
clips:
  archive_root: archive   # relative to this file
detector:
  model: "replay:auto?noise=0.02&seed=2"
"""


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    root = tmp_path_factory.mktemp("cal")
    render_clip(make_scene(11, frames=120), root / "archive", POSE)
    return root


def _png(path):
    import matplotlib.image as mpimg

    return mpimg.imread(path)[..., :3]


def test_preview_changes_with_z_and_x(setup, capsys):
    (setup / "m.yaml").write_text(MANIFEST)
    shots = {}
    for z, x in ((1.0, 0.0), (2.0, 0.0), (1.0, 40.0)):
        out = setup / f"p_{z}_{x}.png"
        assert main(["calibrate", POSE.camera_id, "--manifest", str(setup / "m.yaml"), "--z", str(z), "--x", str(x),
                     "--preview", str(out)]) == 0
        record = json.loads(capsys.readouterr().out)
        assert record["mode"] == "paper" and record["z"] == z and record["x"] == x and not record["saved"]
        shots[(z, x)] = _png(out)
    base = shots[(1.0, 0.0)]
    assert base.shape[0] > 300 and base.std() > 0.05
    for key in ((2.0, 0.0), (1.0, 40.0)):
        assert np.abs(shots[key] - base).mean() > 0.002, f"preview unchanged for z, x = {key}"
    assert (setup / "m.yaml").read_text() == MANIFEST  # no --save: the manifest is not touched


def test_save_round_trips_through_the_schema_and_keeps_comments(setup, capsys):
    path = setup / "m2.yaml"
    path.write_text(MANIFEST)
    assert main(["calibrate", POSE.camera_id, "--manifest", str(path), "--z", "1.7", "--x", "-3.5",
                 "--heading", "81.5", "--save"]) == 0
    assert json.loads(capsys.readouterr().out)["saved"] is True
    text = path.read_text()
    assert "# a hand-kept manifest: these comments must survive a save" in text
    assert "# another camera, untouched by the save" in text and "# relative to this file" in text
    cam = load_manifest(path).camera_table()[POSE.camera_id]
    assert cam.calibration.mode == "paper" and cam.calibration.z == 1.7 and cam.calibration.x == -3.5
    assert cam.heading_deg == 81.5
    other = load_manifest(path).camera_table()["90000.00399"]
    assert other.calibration is None and other.heading_deg is None
    # a later run uses the saved values: the camera's calibration now previews in paper mode without --z/--x
    assert main(["calibrate", POSE.camera_id, "--manifest", str(path)]) == 0
    assert json.loads(capsys.readouterr().out)["mode"] == "paper"


def test_save_refuses_a_value_the_schema_rejects(setup, capsys):
    path = setup / "m3.yaml"
    path.write_text(MANIFEST)
    code = main(["calibrate", POSE.camera_id, "--manifest", str(path), "--z", "1.0", "--heading", "400", "--save"])
    assert code == 0  # headings are taken modulo 360 ...
    assert load_manifest(path).camera_table()[POSE.camera_id].heading_deg == 40.0
    code = main(["calibrate", POSE.camera_id, "--manifest", str(path), "--z", "-2", "--save"])
    assert code == 2 and "not saved" in capsys.readouterr().err  # ... but z must be > 0
    assert load_manifest(path).camera_table()[POSE.camera_id].calibration.z == 1.0


@pytest.fixture(scope="module")
def views(tmp_path_factory):
    """Two clips of one view (another hour: new overlay text) and one clip of another view, one camera id."""
    from datetime import datetime, timezone

    root = tmp_path_factory.mktemp("pool")
    scene = make_scene(11, frames=100)
    a = render_clip(scene, root / "a", POSE, start_utc=datetime(2026, 6, 1, 8, tzinfo=timezone.utc))
    b = render_clip(scene, root / "b", POSE, start_utc=datetime(2026, 6, 1, 17, tzinfo=timezone.utc))
    other = render_clip(make_scene(12, frames=100), root / "c", POSE,
                        start_utc=datetime(2026, 6, 2, 9, tzinfo=timezone.utc))
    (root / "m.yaml").write_text(MANIFEST)
    return root, a, b, other


def test_pooled_camera_is_saved_and_used_only_for_its_view(views, capsys):
    root, a, b, other = views
    manifest = str(root / "m.yaml")
    assert main(["camera", str(a.video), "--pool", str(b.video), "--manifest", manifest, "--json", "--save"]) == 0
    out = json.loads(capsys.readouterr().out)
    cal = load_manifest(root / "m.yaml").camera_table()[POSE.camera_id].calibration
    truth = json.loads(a.truth_json.read_text())["camera"]
    assert cal.mode == "metric" and cal.pooled_clips == 2 and list(cal.image_size) == [352, 288]
    assert cal.camera_height_m == pytest.approx(out["camera_height_m"], abs=1e-4)  # saved to 4 decimals
    assert cal.camera_height_m == pytest.approx(truth["height_m"], rel=0.1)
    assert cal.focal_px == pytest.approx(truth["focal_px"], rel=0.1)
    assert (root / cal.view_signature).is_file() and cal.confidence == pytest.approx(out["confidence"], abs=1e-4)
    assert 0 < cal.scale_rel_error == pytest.approx(out["scale_rel_error"], abs=1e-4)
    assert cal.focal_rel_error == pytest.approx(out["focal_rel_error"], abs=1e-4)
    assert "# another camera, untouched by the save" in (root / "m.yaml").read_text()
    # a later run of the camera's view uses the saved camera; a clip of another view calibrates alone, and says so
    for clip, saved in ((a, True), (other, False)):
        assert main(["run", str(clip.video), "--manifest", manifest, "--out", str(root / "out"), "--max-frames", "40",
                     "--no-rerun"]) == 0
        run_dir = next((root / "out" / POSE.camera_id).glob(f"{clip.video.stem}*"))
        record = json.loads((run_dir / "calibration.json").read_text())
        assert ("saved in the manifest (pooled over 2 clips)" in record["scale_source"]) is saved, record
        assert (record["confidence"] == pytest.approx(cal.confidence)) is saved  # not promoted to 1
        assert (record["scale_rel_error"] == pytest.approx(cal.scale_rel_error)) is saved  # the error travels too
        if saved:  # and the focal length's, into the along-road distances' error
            assert record["focal_rel_error"] == pytest.approx(cal.focal_rel_error)
            assert record["along_road_rel_error"] == pytest.approx(np.hypot(cal.scale_rel_error, cal.focal_rel_error))
        warnings = json.loads((run_dir / "run.json").read_text())["warnings"]
        assert any("the view differs" in w for w in warnings) is not saved, warnings


def test_pooling_leaves_out_a_clip_of_another_view_and_says_so(views, capsys, caplog):
    root, a, b, other = views
    broken = root / "broken.mp4"
    broken.write_bytes(b"\0" * 100)
    code = main(["camera", str(a.video), "--pool", str(other.video), str(broken), str(b.video), "--manifest",
                 str(root / "m.yaml"), "--json"])
    captured = capsys.readouterr()
    out = json.loads(captured.out)
    assert code == 0 and out["pooled"]["inputs"] == 2  # the input and b, the clip of its view
    assert set(out["pooled"]["left_out"]) == {str(other.video), str(broken)}
    assert "does not show the view" in out["pooled"]["left_out"][str(other.video)]
    assert f"--pool: {other.video} left out" in caplog.text and f"--pool: {broken} left out" in caplog.text
    assert any(w.startswith(f"--pool: {broken} left out") for w in out["warnings"])


def test_vp_pools_the_trajectories_of_several_clips(views, capsys):
    from topview.vp.auto import ray_angle_deg

    root, a, b, _ = views
    truth = json.loads(a.truth_json.read_text())["vp_road_px"]
    assert main(["vp", str(a.video), "--pool", str(b.video), "--method", "tracks", "--manifest",
                 str(root / "m.yaml"), "--json"]) == 0
    record = json.loads(capsys.readouterr().out)
    assert record["method"] == "tracks" and ray_angle_deg(record["vp"], truth, 352, 288) < 3.0, record


def test_pooled_tracks_keep_clips_apart():
    import pandas as pd

    from topview.vp.tracks import pool_tracks

    one = pd.DataFrame({"frame": [0, 1, 1], "track_id": [0, 0, 1], "x1": 0.0})
    pooled = pool_tracks([one, one])
    assert pooled["track_id"].tolist() == [0, 0, 1, 2, 2, 3] and pooled["frame"].tolist() == [0, 1, 1, 2, 3, 3]


def test_the_clip_background_is_the_scene_without_its_traffic(tmp_path):
    """A bright "vehicle" crossing a textured scene: the camera is calibrated on the median of frames spread over
    the clip, in which the vehicle is gone (it is in each place for fewer than half the samples)."""
    import av

    from topview.camera.view import clip_background
    from topview.io.video import ClipReader

    h, w, n = 120, 160, 40
    yy, xx = np.mgrid[0:h, 0:w]
    scene = np.dstack([(xx * 1.5) % 256, (yy * 2.0) % 256, np.full((h, w), 90)]).astype(np.uint8)
    path = tmp_path / "crossing.mp4"
    with av.open(str(path), "w") as out:
        stream = out.add_stream("libx264", rate=25)
        stream.width, stream.height, stream.pix_fmt = w, h, "yuv420p"
        stream.options = {"crf": "10"}
        for f in range(n):
            img = scene.copy()
            x = 4 * f
            img[50:80, x:x + 24] = 255
            for packet in stream.encode(av.VideoFrame.from_ndarray(img, format="bgr24")):
                out.mux(packet)
        for packet in stream.encode():
            out.mux(packet)
    background = clip_background(path, samples=10)
    assert background.shape == (h, w, 3)
    err = np.abs(background.astype(int) - scene.astype(int))
    assert np.percentile(err, 99) < 12, np.percentile(err, 99)  # compression noise only: no vehicle anywhere
    with ClipReader(path) as reader:
        first = next(reader.frames(max_frames=1)).image_bgr
    assert np.abs(first[50:80, 0:24].astype(int) - scene[50:80, 0:24].astype(int)).mean() > 50  # it was there


def test_a_camera_surveyed_on_the_map_previews_where_its_survey_puts_it(setup, capsys):
    """A camera whose manifest entry is a survey in lon/lat (the render's true camera: six road points of its BEV,
    placed at its true position and heading) and no heading: `topview calibrate` shows it as the survey has it,
    facing the survey's heading, with the map panel drawn."""
    import yaml

    from topview.camera.pinhole import PinholeCamera
    from topview.geo import bev_to_bng, bng_to_lonlat

    truth = json.loads(next((setup / "archive").glob("*.truth.json")).read_text())["camera"]
    cam = PinholeCamera(truth["width"], truth["height"], truth["focal_px"], truth["height_m"], truth["tilt_deg"], 0.0,
                        truth["roll_deg"])
    px = np.array([[0.1, 0.95], [0.9, 0.95], [0.8, 0.7], [0.2, 0.7], [0.5, 0.8], [0.6, 0.9]]) * [cam.width, cam.height]
    ground = cam.ground_from_image(px)
    lonlat = np.column_stack(bng_to_lonlat(*bev_to_bng(ground[:, 0], ground[:, 1], POSE.lon, POSE.lat, POSE.heading_deg)))
    manifest = yaml.safe_load(MANIFEST)
    entry = manifest["cameras"][1]
    entry.update(calibration={"image_points": px.tolist(), "ground_points": lonlat.tolist(), "ground_crs": "EPSG:4326"})
    del entry["lat"], entry["lon"]
    path = setup / "m_survey.yaml"
    path.write_text(yaml.safe_dump(manifest))
    out = setup / "p_survey.png"
    assert main(["calibrate", POSE.camera_id, "--manifest", str(path), "--preview", str(out)]) == 0
    record = json.loads(capsys.readouterr().out)
    assert record["mode"] == "explicit" and record["heading_deg"] == pytest.approx(POSE.heading_deg, abs=0.1)
    shot = _png(out)
    assert shot.shape[1] > 1.3 * shot.shape[0]  # three panels: the frame, the BEV and the map


def test_a_road_bearing_heads_the_camera_as_the_night_does(setup, capsys):
    """No heading_deg, the road's true bearing (the way the camera looks along it): calibrate reports the view's
    heading from it and the road yaw it measures, as the night places the clip."""
    truth = json.loads(next((setup / "archive").glob("*.truth.json")).read_text())
    path = setup / "m_bearing.yaml"
    path.write_text(MANIFEST.replace(f"    lon: {POSE.lon}\n", f"    lon: {POSE.lon}\n    calibration:\n"
                                     f"      road_bearing_deg: {truth['geo']['road_bearing_deg']:.3f}\n"))
    assert main(["calibrate", POSE.camera_id, "--manifest", str(path)]) == 0
    heading = json.loads(capsys.readouterr().out)["heading_deg"]
    assert abs((heading - POSE.heading_deg + 180) % 360 - 180) < 3.0, heading
