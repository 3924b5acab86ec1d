
import pytest
import yaml

from conftest import DATA, ROOT, needs_data
from topview.io.manifest import ManifestError, load_manifest, parse_manifest
from topview.io.tfl_cameras import load_tfl_cameras
from topview.io.video import camera_id_from_name

GOOD_CAMERA = {"id": "00001.03601", "name": "x", "lat": 51.5, "lon": -0.1}


@pytest.mark.parametrize("data, where, what", [
    ({"cameras": [{**GOOD_CAMERA, "lat": 123}]}, "cameras[0].lat", "less than or equal to 90"),
    ({"cameras": [{**GOOD_CAMERA, "id": "1.2"}]}, "cameras[0].id", "should match pattern"),
    ({"cameras": [GOOD_CAMERA, {**GOOD_CAMERA, "lon": 0}]}, "cameras", "listed twice"),
    ({"cameras": [{"id": "00001.03601", "name": "half a position", "lat": 51.5}]}, "cameras[0]",
     "give lat and lon together"),
    ({"cameras": [{**GOOD_CAMERA, "lat": -0.1, "lon": 51.5}]}, "cameras[0]", "lat and lon look swapped"),
    ({"cameras": [{**GOOD_CAMERA, "lat": 0, "lon": 0}]}, "cameras[0]", "missing position's usual placeholder"),
    ({"cameras": [{**GOOD_CAMERA, "lat": 40.71, "lon": -74.0}]}, "cameras[0]",
     "outside the British National Grid's area"),
    ({"detector": {"score_threshold": 2}}, "detector.score_threshold", "less than or equal to 1"),
    ({"tracker": {"name": "sort"}}, "tracker.name", "'bytetrack' or 'deepsort'"),
    ({"models": {"m": {"file": "a.onnx", "sha256": "xyz"}}}, "models.m.sha256", "should match pattern"),
    ({"clips": {"glob": "*.mp4"}}, "clips", "archive_root"),
    ({"cameras": [{**GOOD_CAMERA, "calibration": {"image_points": [[0, 0]], "ground_points": [[0, 0]]}}]},
     "cameras[0].calibration", "at least 4"),
    ({"detecter": {}}, "detecter", "Extra inputs are not permitted"),
    ({"cameras": [{**GOOD_CAMERA, "calibration": {"lane_width_m": 35}}]}, "cameras[0].calibration.lane_width_m",
     "less than or equal to 5"),  # centimetres or feet by mistake
    ({"detector": {"input_size": 600}}, "detector.input_size", "multiple of 32"),
    ({"geometry": {"class_sizes_m": {"car": [450, 180, 150]}}}, "geometry.class_sizes_m", "not feet or centimetres"),
    ({"geometry": {"class_sizes_m": {"van": [5, 2, 2]}}}, "geometry.class_sizes_m", "'person', 'bicycle'"),
    ({"geometry": {"road_standards": "FR"}}, "geometry.road_standards", "known: CZ, GB"),
    ({"geometry": {"lane_width_m": 12}}, "geometry.lane_width_m", "less than or equal to 5"),
    ({"tracker": {"class_score_scale": {"pedestrian": 0.5}}}, "tracker.class_score_scale", "unknown class 'pedestrian'"),
    ({"tracker": {"class_score_scale": {"person": 2}}}, "tracker.class_score_scale", "not a factor in (0, 1]"),
])
def test_errors_name_file_key_and_problem(tmp_path, data, where, what):
    path = tmp_path / "m.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ManifestError) as err:
        load_manifest(path)
    message = str(err.value)
    assert str(path) in message and where in message and what in message, message


def test_batch_reading_leaves_out_only_the_bad_camera_entries(tmp_path):
    """A night over hundreds of cameras is not stopped by one entry: skip_bad_cameras leaves out each camera
    entry that does not validate, and both entries of an id listed twice, naming them; strict reading still
    refuses the file, and a bad setting outside the cameras refuses it either way."""
    cameras = [GOOD_CAMERA,
               {"id": "00001.07355", "lat": 51.5},  # half a position
               {"id": "00001.08926", "heading_deg": 400},
               {"id": "00001.09731", "lat": 51.6, "lon": -0.25}, {"id": "00001.09731", "lat": 51.7, "lon": -0.25},
               {"id": "1.2"}, "not a mapping"]
    path = tmp_path / "m.yaml"
    path.write_text(yaml.safe_dump({"cameras": cameras}))
    with pytest.raises(ManifestError):
        load_manifest(path)
    m = load_manifest(path, skip_bad_cameras=True)
    assert [c.id for c in m.cameras] == ["00001.03601"]
    problems = dict(m.camera_problems[:3])
    assert "cameras[1]" in problems["00001.07355"] and "lat and lon together" in problems["00001.07355"]
    assert "cameras[2].heading_deg" in problems["00001.08926"] and "400" in problems["00001.08926"]
    assert [p for i, p in m.camera_problems if i == "00001.09731"] == [
        "cameras[3]: camera id 00001.09731 is listed twice (also cameras[4]); neither entry is used",
        "cameras[4]: camera id 00001.09731 is listed twice (also cameras[3]); neither entry is used"]
    unnamed = [p for i, p in m.camera_problems if i is None]
    assert len(unnamed) == 2 and "cameras[5].id" in unnamed[0] and "cameras[6]" in unnamed[1]
    path.write_text(yaml.safe_dump({"cameras": cameras, "detector": {"score_threshold": 2}}))
    with pytest.raises(ManifestError, match="detector.score_threshold"):
        load_manifest(path, skip_bad_cameras=True)


def test_yaml_syntax_error_gives_line(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("cameras:\n  - id: 1\n   name: [unclosed\n")
    with pytest.raises(ManifestError, match=r"bad.yaml: not valid YAML at line \d+"):
        load_manifest(path)


def test_missing_file_is_clear(tmp_path):
    with pytest.raises(ManifestError, match="does not exist"):
        load_manifest(tmp_path / "nope.yaml")


def test_defaults_and_relative_paths(tmp_path):
    (tmp_path / "clips").mkdir()
    for name in ("a_00001.00001.mp4", "b_00001.00002.mp4"):
        (tmp_path / "clips" / name).write_bytes(b"")
    path = tmp_path / "m.yaml"
    path.write_text(yaml.safe_dump({"clips": {"archive_root": "clips", "glob": "*.mp4",
                                              "files": ["clips/a_00001.00001.mp4"]}}))
    m = load_manifest(path)
    assert m.tracker.name == "bytetrack" and m.analytics.proximity_threshold_m == 2.0
    assert [p.name for p in m.clip_paths()] == ["a_00001.00001.mp4", "b_00001.00002.mp4"]


@needs_data
def test_project_manifest_validates_and_merges_tfl_cameras():
    m = load_manifest(ROOT / "data_manifest.yaml")
    table = m.camera_table()
    assert len(table) > 900
    assert table["00001.03601"].name == "Blackfriars Rd/Stamford St"
    external = [d for d in m.datasets if d.kind == "external"]
    assert len(external) == 6 and not any(d.available for d in external)  # the paper's six, none here
    clips = next(d for d in m.datasets if d.kind == "clips")
    trained_on = {m.clip_camera_id(c) for c in m.resolve(clips.path).glob("*.mp4")}
    evaluated_on = {m.clip_camera_id(c) for c in (DATA / "jamcam_labelled" / "videos").glob("*.mp4")}
    assert trained_on and evaluated_on and not trained_on & evaluated_on  # VP training never sees a test camera
    assert any(p.name.endswith("00001.07355.mp4") for p in m.clip_paths())


@needs_data
def test_tfl_loader_matches_media_index():
    import json

    index = json.loads((DATA / "jamcam_media_index.json").read_text())
    table = load_tfl_cameras(DATA / "tfl_cameras/tfl_place_type_jamcam_2020.csv",
                             DATA / "tfl_cameras/jamcams.geojson")
    for entry in index.values():
        cam = table[entry["camera_id"]]
        assert cam.lat == pytest.approx(entry["tfl_geojson_2024"]["lat"], abs=1e-4)
        assert cam.lon == pytest.approx(entry["tfl_geojson_2024"]["lon"], abs=1e-4)


def test_missing_metadata_file_warns_not_crashes(tmp_path, caplog):
    m = parse_manifest({"camera_metadata": {"tfl_csv": str(tmp_path / "missing.csv")}, "cameras": [GOOD_CAMERA]})
    assert list(m.camera_table()) == ["00001.03601"]
    assert "does not exist" in caplog.text


def test_archive_layout_reads_camera_and_day_from_folders(tmp_path):
    """``clips.naming``: ``**`` crosses folders, ``*`` does not; a camera id in the file name wins; a clip outside
    the archive root, or off the layout, has neither."""
    from datetime import date

    m = parse_manifest({"clips": {"archive_root": str(tmp_path), "naming": "{camera_id}/{date}/**/*.mp4"}})
    clip = tmp_path / "00001.03601" / "2026-01-02" / "a" / "b" / "x.mp4"
    assert m.clip_camera_id(clip) == "00001.03601" and m.clip_day(clip) == date(2026, 1, 2)
    named = tmp_path / "00001.03601" / "2026-01-02" / "2019-06-28_13-02-35.5_00001.07355.mp4"
    assert m.clip_camera_id(named) == "00001.07355" and m.clip_day(named) == date(2019, 6, 28)
    assert m.clip_camera_id(tmp_path.parent / "00001.03601" / "2026-01-02" / "x.mp4") is None  # outside the root
    assert m.clip_day(tmp_path / "00001.03601" / "Jan-02" / "x.mp4") is None  # not a YYYY-MM-DD folder
    flat = parse_manifest({"clips": {"archive_root": str(tmp_path), "naming": "{date}/{camera_id}/*.mp4"}})
    assert flat.clip_camera_id(tmp_path / "2026-01-02" / "00001.03601" / "deeper" / "x.mp4") is None


@needs_data
def test_an_entry_adds_to_tfls_camera_and_a_camera_without_coordinates_is_kept(tmp_path, caplog):
    """A manifest entry of a TfL camera needs only what it adds (a heading): name and position come from TfL's
    metadata. A camera with no coordinates anywhere is kept, with its calibration, and named in a warning."""
    path = tmp_path / "m.yaml"
    path.write_text(yaml.safe_dump({
        "camera_metadata": {"tfl_csv": str(DATA / "tfl_cameras" / "tfl_place_type_jamcam_2020.csv"),
                            "tfl_geojson": str(DATA / "tfl_cameras" / "jamcams.geojson")},
        "cameras": [{"id": "00001.03601", "heading_deg": 350},
                    {"id": "00001.99999", "name": "not TfL's", "calibration": {"lane_width_m": 3.0}}]}))
    table = load_manifest(path).camera_table()
    tfl = load_tfl_cameras(DATA / "tfl_cameras" / "tfl_place_type_jamcam_2020.csv",
                           DATA / "tfl_cameras" / "jamcams.geojson")["00001.03601"]
    cam = table["00001.03601"]
    assert (cam.lat, cam.lon, cam.name) == (tfl.lat, tfl.lon, tfl.name) and cam.heading_deg == 350
    lost = table["00001.99999"]
    assert not lost.has_position and lost.calibration.lane_width_m == 3.0
    assert "cameras[1] (00001.99999) has no lat/lon" in caplog.text


@needs_data
@pytest.mark.parametrize("garbage", [b'{"features": [', b"[1, 2]", b"\xff\xfe\x00 not text"])
def test_corrupt_tfl_metadata_is_a_warning_and_the_other_file_still_counts(tmp_path, caplog, garbage):
    """A truncated or wrong GeoJSON download must not fail every clip of the night: its cameras are unknown
    (named in a warning), the CSV's cameras and the manifest's own entries stay."""
    bad = tmp_path / "jamcams.geojson"
    bad.write_bytes(garbage)
    path = tmp_path / "m.yaml"
    path.write_text(yaml.safe_dump({
        "camera_metadata": {"tfl_csv": str(DATA / "tfl_cameras" / "tfl_place_type_jamcam_2020.csv"),
                            "tfl_geojson": str(bad)},
        "cameras": [{"id": "00001.99999", "lat": 51.5, "lon": -0.1}]}))
    table = load_manifest(path).camera_table()
    assert f"{bad}: not readable TfL camera metadata" in caplog.text
    assert "00001.99999" in table and table["00001.03601"].has_position and len(table) > 100


@needs_data
def test_a_tfl_position_off_the_grid_is_dropped_not_mapped(tmp_path, caplog):
    """TfL rows whose position cannot be on the national grid (lat and lon swapped, the (0, 0) placeholder) would
    put a camera's road users thousands of km away in every GeoPackage. They keep their name and view, lose the
    position, and the row is named; another file's good position for the camera stands."""
    import csv

    src = DATA / "tfl_cameras" / "tfl_place_type_jamcam_2020.csv"
    with src.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    good = load_tfl_cameras(csv_path=src)
    swapped, nulled = rows[0], rows[1]
    swapped["lat"], swapped["lon"] = swapped["lon"], swapped["lat"]
    nulled["lat"] = nulled["lon"] = "0"
    bad = tmp_path / "tfl.csv"
    with bad.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    table = load_tfl_cameras(csv_path=bad)
    ids = [camera_id_from_name(r["id"]) for r in (swapped, nulled)]
    for cam_id in ids:
        assert not table[cam_id].has_position and table[cam_id].name == good[cam_id].name
    assert f"{bad} line 2 (camera {ids[0]})" in caplog.text and "look swapped" in caplog.text
    assert f"{bad} line 3 (camera {ids[1]})" in caplog.text and "placeholder" in caplog.text
    assert len(table) == len(good) and sum(c.has_position for c in table.values()) == len(good) - 2

    geojson = DATA / "tfl_cameras" / "jamcams.geojson"
    both = load_tfl_cameras(csv_path=bad, geojson_path=geojson)  # the GeoJSON's positions are good
    assert all(both[i].lonlat == load_tfl_cameras(geojson_path=geojson)[i].lonlat for i in ids)

    import json

    swapped_feature = {"type": "Feature", "geometry": {"type": "Point", "coordinates": [51.5, -0.1]},
                       "properties": {"id": swapped["id"], "commonName": "newer name", "view": "North"}}
    bad_geojson = tmp_path / "jamcams.geojson"
    bad_geojson.write_text(json.dumps({"type": "FeatureCollection", "features": [swapped_feature]}))
    newer = load_tfl_cameras(csv_path=src, geojson_path=bad_geojson)[ids[0]]  # the CSV's position stands
    assert newer.lonlat == good[ids[0]].lonlat and (newer.name, newer.view) == ("newer name", "North")

    merged = parse_manifest({"cameras": [{"id": ids[0], "lat": 51.5, "lon": -0.1}]})  # an entry can give it
    assert merged.cameras[0].lonlat == (-0.1, 51.5)
