"""GeoPackage read back through GDAL (pyogrio) and geopandas; the analytics and report commands end to end."""

from __future__ import annotations

import json
import shutil

import geopandas as gpd
import numpy as np
import pandas as pd
import pyogrio
import pytest

from conftest import CLIP_03601, needs_data, needs_models
from topview.analytics.camera_day import AnalyticsConfig, analyse_camera
from topview.cli import main
from topview.outputs.geopackage import LAYERS, write_geopackage
from topview.synth import GeoPose, make_scene, render_clip

POSE = GeoPose("90000.00031", "Synthetic: Whitehall", 51.5040, -0.1265, 10.0)


@pytest.fixture(scope="module")
def synth_clip(tmp_path_factory):
    from datetime import datetime, timezone

    root = tmp_path_factory.mktemp("gis")
    clip = render_clip(make_scene(33, frames=75, n_close_pairs=2), root / "archive", POSE,
                       datetime(2026, 6, 1, 9, 15, tzinfo=timezone.utc))
    return root, clip


@pytest.fixture(scope="module")
def truth_positions(synth_clip):
    _, clip = synth_clip
    o = pd.read_parquet(clip.objects)
    return pd.DataFrame({"t_s": o["t_s"], "track_id": o["object_id"], "class": o["class"], "x": o["easting"],
                         "y": o["northing"]})


def test_geopackage_read_back_every_layer_crs_and_field(tmp_path, truth_positions):
    result = analyse_camera(truth_positions, POSE.camera_id)
    path = write_geopackage(tmp_path / "cam.gpkg", result.layers, {"date": "2026-06-01"})
    listed = dict(map(tuple, pyogrio.list_layers(path)))
    assert listed == {name: geom for name, (geom, _) in LAYERS.items()}
    for name, gdf in result.layers.items():
        info = pyogrio.read_info(path, layer=name)
        assert info["crs"] == "EPSG:27700", name
        assert info["features"] == len(gdf), name
        fields = set(info["fields"])
        assert set(gdf.columns) - {"geometry"} <= fields, (name, set(gdf.columns) - fields)
        assert "Powered by TfL Open Data" in info["layer_metadata"]["DESCRIPTION"]
        back = gpd.read_file(path, layer=name)
        assert back.crs.to_epsg() == 27700
    assert pyogrio.read_info(path, layer="cameras")["dataset_metadata"]["attribution"] == "Powered by TfL Open Data"
    occ = gpd.read_file(path, layer="occupancy")
    assert occ["dwell_s"].sum() == pytest.approx(result.layers["occupancy"]["dwell_s"].sum())
    assert np.allclose(occ.geometry.area, occ["cell_m"] ** 2)
    ev = gpd.read_file(path, layer="proximity_events")
    assert (ev["min_distance_m"] < 2.0).all() and len(ev) == result.summary["contact_events"]
    obs = gpd.read_file(path, layer="observations")
    assert str(obs["time_utc"].dtype).startswith("datetime64")
    assert np.allclose(obs.geometry.x, obs["easting"]) and obs["stationary"].dtype == bool


def test_analytics_command_on_a_csv_in_another_crs(tmp_path, truth_positions, capsys):
    from pyproj import Transformer

    tf = Transformer.from_crs("EPSG:27700", "EPSG:32630", always_xy=True)  # UTM 30N metres
    utm = truth_positions.copy()
    utm["x"], utm["y"] = tf.transform(utm["x"].to_numpy(), utm["y"].to_numpy())
    utm.to_csv(tmp_path / "positions.csv", index=False)
    (tmp_path / "m.yaml").write_text("cameras: []\n")
    assert main(["analytics", str(tmp_path / "positions.csv"), "--camera", "ext.1", "--out", str(tmp_path / "o"),
                 "--crs", "EPSG:32630", "--start", "2026-06-01T09:15:00", "--manifest", str(tmp_path / "m.yaml"),
                 "--no-clean"]) == 0
    summary = json.loads(capsys.readouterr().out)
    back = gpd.read_file(summary["gpkg"], layer="observations")
    # back on the national grid within the Helmert transform's metre-level absolute accuracy
    assert np.abs(back["easting"].to_numpy() - np.sort(truth_positions["x"].to_numpy())[0]).min() < 5
    direct = analyse_camera(truth_positions, "ref", config=AnalyticsConfig(clean=False)).summary
    assert abs(summary["pair_instants"] - direct["pair_instants"]) <= 0.02 * direct["pair_instants"] + 2
    hourly = pd.read_csv(tmp_path / "o" / "ext.1_hourly.csv")
    assert hourly["hour_start_utc"].str.startswith("2026-06-01 09:00").all()


def test_analytics_command_names_the_missing_column(tmp_path, capsys):
    pd.DataFrame({"t_s": [0.0], "id": [1], "class": ["person"], "x": [0.0], "y": [0.0]}).to_parquet(tmp_path / "p.parquet")
    assert main(["analytics", str(tmp_path / "p.parquet"), "--camera", "c", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "p.parquet" in err and "track_id" in err
    (tmp_path / "bad.parquet").write_bytes(b"not parquet")
    assert main(["analytics", str(tmp_path / "bad.parquet"), "--camera", "c", "--out", str(tmp_path)]) == 2
    assert "bad.parquet" in capsys.readouterr().err


def test_report_over_pipeline_runs_with_a_broken_one(synth_clip, tmp_path):
    import matplotlib.image as mpimg
    import yaml

    root, clip = synth_clip
    manifest = tmp_path / "m.yaml"
    manifest.write_text(yaml.safe_dump({
        "cameras": [{"id": POSE.camera_id, "name": POSE.name, "lat": POSE.lat, "lon": POSE.lon,
                     "heading_deg": POSE.heading_deg}],
        "detector": {"model": "replay:auto?noise=0.02&seed=3"}, "outputs": {"root": str(tmp_path / "runs")}}))
    assert main(["run", str(clip.video), "--manifest", str(manifest), "--out", str(tmp_path / "runs"),
                 "--no-rerun", "-q"]) == 0
    # a second camera's run whose parquet is corrupt: reported, the rest of the day still reported
    good = next((tmp_path / "runs").glob("*/*/run.json")).parent
    broken = tmp_path / "runs" / "90000.00099" / good.name.replace("00031", "00099")
    shutil.copytree(good, broken)
    (broken / "tracks.parquet").write_bytes(b"garbage")
    meta = json.loads((broken / "run.json").read_text())
    (broken / "run.json").write_text(json.dumps(meta | {"camera_id": "90000.00099"}))
    assert main(["report", "--manifest", str(manifest), "--date", "2026-06-01", "--out", str(tmp_path / "rep")]) == 0
    day = tmp_path / "rep" / "2026-06-01"
    html = (day / "report.html").read_text()
    assert 'src="map.png"' in html and "Powered by TfL Open Data" in html and "90000.00099" in html
    assert "Read the counts as a floor." in html and "4 in 10 of the people" in html  # the measured people recall
    from topview.camera.calibrate import DEFAULT_HFOV_DEG  # the legend names the prior the calibration takes

    assert f"the {DEFAULT_HFOV_DEG:.0f}&deg; field-of-view prior" in html
    assert f"{POSE.lon:.5f}" in html and f"{POSE.lat:.5f}" in html  # degrees to ~1 m, not 0.1 deg (~10 km)
    # a camera-day of one clip has no height spread: its cell reads as missing, not "NaN" (nor "None")
    assert ">NaN<" not in html and ">None<" not in html and ">nan" not in html and ">—<" in html
    img = mpimg.imread(day / "map.png")
    assert img.shape[0] > 400 and img.shape[1] > 400
    cams = pd.read_csv(day / "cameras.csv", dtype={"camera_id": str})  # as tables.write_csv tells
    assert list(cams["camera_id"]) == [POSE.camera_id]
    hourly = pd.read_csv(day / "contacts_hourly.csv", dtype={"camera_id": str})
    # measured columns to their unit's decimals (seconds summed from sample periods would print 80.08000000002357)
    from topview.outputs.tables import csv_decimals

    for name, table in (("cameras.csv", cams), ("contacts_hourly.csv", hourly)):
        rows = (day / name).read_text().splitlines()
        header, first = rows[0].split(","), rows[1].split(",")
        decimals = csv_decimals(header)
        assert {"lon", "lat", "easting"} <= set(decimals) or name != "cameras.csv"
        for column, text in zip(header, first):
            if column in decimals and "." in text:
                assert len(text.split(".")[1]) <= decimals[column], (name, column, text)
    assert cams["lon"].iloc[0] == pytest.approx(POSE.lon, abs=1e-6) and "person_s" in hourly
    # each class's road users, in the cameras and hourly tables alike, and near what the scene drew (a replay of
    # its boxes with 2% noise: the tracker and the cleaning may split or lose one)
    from topview.analytics.counts import OBSERVED_FIELDS

    drawn = pd.read_parquet(synth_clip[1].objects).groupby("class")["object_id"].nunique()
    for cls, field in OBSERVED_FIELDS.items():
        assert cams[field].iloc[0] == hourly[field].sum(), field  # one clip, one hour
        assert abs(cams[field].iloc[0] - drawn.get(cls, 0)) <= max(1, 0.2 * drawn.get(cls, 0)), (cls, drawn)
    assert f"other road users tracked: <b>cars {int(cams['cars_observed'].iloc[0]):,}, buses " in html
    assert hourly["contact_events"].sum() == cams["contact_events"].sum()
    city = day / "london.gpkg"
    assert len(gpd.read_file(city, layer="proximity_events")) == cams["contact_events"].sum()
    cam_layer = gpd.read_file(day / f"{POSE.camera_id}.gpkg", layer="cameras")
    assert cam_layer["area_source"].iloc[0] == "camera model"
    assert cam_layer["heading_source"].iloc[0] == "manifest" and cams["heading_source"].iloc[0] == "manifest"
    # how far the camera's calibration can be trusted travels with it to the GIS layer and the report
    calibration = json.loads((good / "calibration.json").read_text())
    assert cam_layer["calibration_confidence"].iloc[0] == pytest.approx(calibration["confidence"])
    assert cam_layer["camera_height_m"].iloc[0] == pytest.approx(calibration["camera_height_m"])
    assert 0 < calibration["scale_rel_error"] < 0.25  # its size evidence states how far its distances can be off
    assert "the size evidence of its clips" not in html  # ... and that is not a problem
    assert cam_layer["scale_rel_error"].iloc[0] == pytest.approx(calibration["scale_rel_error"])
    assert cams["scale_rel_error"].iloc[0] == pytest.approx(calibration["scale_rel_error"], abs=5e-4)  # 3 decimals
    for key in ("along_road_rel_error", "across_road_rel_error"):  # the focal length's share, by direction
        assert calibration[key] >= calibration["scale_rel_error"]
        assert cam_layer[key].iloc[0] == pytest.approx(calibration[key])
        assert cams[key].iloc[0] == pytest.approx(cam_layer[key].iloc[0], abs=5e-4)
        assert key in html
    # ... and into the range of its counts, in the layer, cameras.csv and the report's totals
    low, high = cam_layer["contact_events_low"].iloc[0], cam_layer["contact_events_high"].iloc[0]
    assert low <= cams["contact_events"].iloc[0] <= high and cams["contact_events_high"].iloc[0] == high
    assert f"({int(cams['contact_events_low'].sum()):,}–{int(cams['contact_events_high'].sum()):,} within the " \
           "cameras' stated distance errors)" in html
    assert cam_layer["unstable_focal_clips"].iloc[0] == (not calibration["stability"]["stable"])
    assert cam_layer["prior_focal_clips"].iloc[0] == ("prior" in calibration["focal_source"])
    assert cam_layer["moved_clips"].iloc[0] == 0 and cams["moved_clips"].iloc[0] == 0 and "moved_clips" in html
    assert cam_layer["implausible_speed_clips"].iloc[0] == (calibration["speed_check"]["implausible_share"] > 0.05)
    assert "implausible_speed_clips" in cams and "implausible_speed_clips" in html
    assert cams["unstable_focal_clips"].iloc[0] == cam_layer["unstable_focal_clips"].iloc[0]
    assert "unstable_focal_clips" in html
    area = gpd.read_file(day / f"{POSE.camera_id}.gpkg", layer="camera_areas").geometry.iloc[0]
    obs = gpd.read_file(day / f"{POSE.camera_id}.gpkg", layer="observations")
    assert obs.within(area.buffer(5)).mean() > 0.9  # the analysed area is where the road users are seen


def test_a_camera_whose_clips_disagree_on_its_height_is_flagged(synth_clip, tmp_path):
    """Two clips of one camera an hour apart, calibrated at h and 2h (as JamCam 07450's three clips were, 4.6 to
    10.5 m): one pole has one height, so the cameras layer, cameras.csv and the report's problems say 2.0x. The
    later clip also states a 40% scale error (07450 states 92%), a problem of its own."""
    import yaml

    _, clip = synth_clip
    manifest = tmp_path / "m.yaml"
    manifest.write_text(yaml.safe_dump({
        "cameras": [{"id": POSE.camera_id, "lat": POSE.lat, "lon": POSE.lon, "heading_deg": POSE.heading_deg}],
        "detector": {"model": "replay:auto?noise=0.02&seed=3"}, "outputs": {"root": str(tmp_path / "runs")}}))
    assert main(["run", str(clip.video), "--manifest", str(manifest), "--no-rerun", "-q"]) == 0
    first = next((tmp_path / "runs").glob("*/*/run.json")).parent
    later = first.parent / first.name.replace("09-15-00", "10-15-00")
    shutil.copytree(first, later)
    meta = json.loads((later / "run.json").read_text())
    (later / "run.json").write_text(json.dumps(meta | {"start_time_utc": "2026-06-01T10:15:00+00:00"}))
    calibration = json.loads((later / "calibration.json").read_text())
    height = calibration["camera_height_m"]
    (later / "calibration.json").write_text(json.dumps(calibration | {"camera_height_m": 2 * height,
                                                                      "scale_rel_error": 0.4}))
    assert main(["report", "--manifest", str(manifest), "--date", "2026-06-01", "--out", str(tmp_path / "rep")]) == 0
    day = tmp_path / "rep" / "2026-06-01"
    cams = pd.read_csv(day / "cameras.csv")
    assert cams["clips"].iloc[0] == 2 and cams["camera_height_spread"].iloc[0] == pytest.approx(2.0)
    layer = gpd.read_file(day / f"{POSE.camera_id}.gpkg", layer="cameras")
    assert layer["camera_height_spread"].iloc[0] == pytest.approx(2.0)
    html = (day / "report.html").read_text()
    assert f"{POSE.camera_id}: its 2 clips put the camera {height:.1f}-{2 * height:.1f} m high (2.0x apart" in html
    # the worse clip's stated scale error is the camera-day's, and at 25% or more a problem of its own
    assert cams["scale_rel_error"].iloc[0] == pytest.approx(0.4)
    assert f"{POSE.camera_id}: the size evidence of its clips (road users, lanes) disagrees, a 40% error" in html


def test_report_counts_a_camera_without_a_heading(synth_clip, tmp_path):
    """TfL publishes no headings, so most cameras have none: their contacts are still counted (in BEV metres,
    the same as with the heading) and reported at the camera's position; nothing is put on the map for them."""
    import yaml

    from topview.geo.transform import lonlat_to_bng

    _, clip = synth_clip
    camera = {"id": POSE.camera_id, "name": POSE.name, "lat": POSE.lat, "lon": POSE.lon}
    days = {}
    for label, entry in (("heading", camera | {"heading_deg": POSE.heading_deg}), ("none", camera)):
        manifest = tmp_path / f"{label}.yaml"
        manifest.write_text(yaml.safe_dump({"cameras": [entry], "detector": {"model": "replay:auto?noise=0.02&seed=3"},
                                            "outputs": {"root": str(tmp_path / label / "runs")}}))
        assert main(["run", str(clip.video), "--manifest", str(manifest), "--no-rerun", "-q"]) == 0
        assert main(["report", "--manifest", str(manifest), "--date", "2026-06-01",
                     "--out", str(tmp_path / label / "rep")]) == 0
        days[label] = tmp_path / label / "rep" / "2026-06-01"
    with_heading, without = (pd.read_csv(days[k] / "cameras.csv").iloc[0] for k in ("heading", "none"))
    assert with_heading["contact_events"] > 0
    for col in ("pair_instants", "contact_events", "people_exposed", "people_observed", "observations"):
        assert without[col] == with_heading[col], col
    assert bool(with_heading["on_map"]) and not bool(without["on_map"])
    east, north = lonlat_to_bng(POSE.lon, POSE.lat)
    assert (without["easting"], without["northing"]) == pytest.approx((float(east), float(north)))
    gpkg = days["none"] / f"{POSE.camera_id}.gpkg"
    counts = {name: pyogrio.read_info(gpkg, layer=name)["features"] for name in LAYERS}
    assert counts["observations"] == counts["tracks"] == counts["occupancy"] == 0
    assert counts["proximity_events"] == without["contact_events"] and counts["cameras"] == 1
    hourly = [pd.read_csv(days[k] / "contacts_hourly.csv") for k in ("heading", "none")]
    pd.testing.assert_frame_equal(hourly[0], hourly[1])
    html = (days["none"] / "report.html").read_text()
    assert "<i>on_map</i> false (1 of 1 cameras" in html and "heading_deg" in html
    assert ">None<" not in html  # its missing heading reads as missing
    # a camera with neither a heading nor a position cannot be placed at all: said, left out, the rest reported
    good = next((tmp_path / "none" / "runs").glob("*/*/run.json")).parent
    stray = tmp_path / "none" / "runs" / "90000.00098" / good.name.replace("00031", "00098")
    shutil.copytree(good, stray)
    meta = json.loads((stray / "run.json").read_text())
    (stray / "run.json").write_text(json.dumps(meta | {"camera_id": "90000.00098"}))
    calibration = json.loads((stray / "calibration.json").read_text())
    (stray / "calibration.json").write_text(json.dumps(calibration | {"camera_lat": None, "camera_lon": None}))
    assert main(["report", "--manifest", str(tmp_path / "none.yaml"), "--date", "2026-06-01",
                 "--out", str(tmp_path / "none" / "rep2")]) == 0
    day2 = tmp_path / "none" / "rep2" / "2026-06-01"
    assert list(pd.read_csv(day2 / "cameras.csv")["camera_id"].astype(str)) == [POSE.camera_id]
    assert "90000.00098: no lat/lon" in (day2 / "report.html").read_text()


@needs_data
@needs_models
def test_real_jamcam_clip_to_geopackage(tmp_path):
    """The whole chain on real footage: a TfL JamCam clip (Blackfriars Rd, 60 frames, the YOLOX detector) ->
    tracks, 3D boxes, metric BEV, map -> the day report's GeoPackage, read back through GDAL. The heading is
    given (TfL publishes none; 350 deg is a stand-in, not a survey): what is checked is the chain, that every
    layer is there in EPSG:27700 and that the road users land within 200 m of the camera."""
    import yaml
    from pyproj import Transformer

    lat, lon = 51.5072, -0.10443  # TfL's position of 00001.03601
    manifest = tmp_path / "m.yaml"
    manifest.write_text(yaml.safe_dump({
        "cameras": [{"id": "00001.03601", "name": "Blackfriars Rd/Stamford St", "lat": lat, "lon": lon,
                     "heading_deg": 350.0}],
        "geometry": {"class_sizes_m": {"car": [4.2, 1.75, 1.5]}},  # a fleet's own car size reaches the layers
        "outputs": {"root": str(tmp_path / "runs")}}))
    assert main(["run", str(CLIP_03601), "--manifest", str(manifest), "--max-frames", "60", "--no-rerun", "-q"]) == 0
    run = tmp_path / "runs" / "00001.03601" / CLIP_03601.stem
    tracks = pd.read_parquet(run / "tracks.parquet")
    assert tracks["easting"].notna().mean() > 0.8, "most observations georeferenced"
    assert main(["report", "--manifest", str(manifest), "--date", "2019-06-28", "--out", str(tmp_path / "rep")]) == 0
    gpkg = tmp_path / "rep" / "2019-06-28" / "00001.03601.gpkg"
    assert {name for name, _ in pyogrio.list_layers(gpkg)} == set(LAYERS)
    east, north = Transformer.from_crs("EPSG:4326", "EPSG:27700", always_xy=True).transform(lon, lat)
    obs = pyogrio.read_dataframe(gpkg, layer="observations")
    assert obs.crs.to_epsg() == 27700 and len(obs) > 50
    distance = np.hypot(obs.geometry.x - east, obs.geometry.y - north)
    assert distance.max() < 200, distance.max()
    assert set(obs["class"]) <= {"person", "bicycle", "car", "motorcycle", "bus", "truck"}
    assert obs["source_track_id"].nunique() <= tracks["track_id"].nunique()
    cars = obs[obs["class"] == "car"]
    assert len(cars) and (cars["length_m"] == 4.2).all() and (obs.loc[obs["class"] == "bus", "length_m"] == 11).all()
    cams = pyogrio.read_dataframe(gpkg, layer="cameras")
    assert list(cams["camera_id"]) == ["00001.03601"] and cams["observations"].iloc[0] == len(obs)
    assert np.hypot(cams.geometry.x[0] - east, cams.geometry.y[0] - north) < 1  # the camera where TfL puts it
    cells = pyogrio.read_dataframe(gpkg, layer="occupancy")
    assert len(cells) and cells.crs.to_epsg() == 27700


@needs_data
@needs_models
def test_real_jamcam_clip_surveyed_in_lon_lat_to_geopackage(tmp_path):
    """A camera the manifest knows only by its survey: six pixels of the Blackfriars Rd clip and where they lie in
    lon/lat (EPSG:4326, as clicked on a web map; here those of a pinhole like our automatic camera of this view,
    standing at TfL's position and looking at 350 deg). No lat/lon, no heading: the survey places the camera, its
    road users and the ground it sees on the national grid, and the report's layers agree with one another."""
    import yaml
    import shapely

    from topview.camera.pinhole import PinholeCamera
    from topview.geo import bev_to_bng, bng_to_lonlat, lonlat_to_bng

    lat, lon, heading = 51.5072, -0.10443, 350.0
    cam = PinholeCamera(352, 288, 305.0, 12.2, 35.3, 0.0, 0.0)
    ground = np.array([[-8, 12], [8, 12], [10, 45], [-10, 45], [0, 25.0], [4, 18]])
    px, _ = cam.project(np.column_stack([ground, np.zeros(len(ground))]))
    survey = np.column_stack(bng_to_lonlat(*bev_to_bng(ground[:, 0], ground[:, 1], lon, lat, heading)))
    manifest = tmp_path / "m.yaml"
    manifest.write_text(yaml.safe_dump({
        "cameras": [{"id": "00001.03601", "calibration": {"image_points": px.tolist(),
                                                          "ground_points": survey.tolist(),
                                                          "ground_crs": "EPSG:4326"}}],
        "outputs": {"root": str(tmp_path / "runs")}}))
    assert main(["run", str(CLIP_03601), "--manifest", str(manifest), "--max-frames", "60", "--no-frames", "-q"]) == 0
    run = tmp_path / "runs" / "00001.03601" / CLIP_03601.stem
    calibration = json.loads((run / "calibration.json").read_text())
    assert calibration["mode"] == "explicit" and calibration["heading_deg"] == pytest.approx(heading, abs=0.05)
    assert "survey" in calibration["heading_source"]
    east, north = lonlat_to_bng(lon, lat)
    placed = lonlat_to_bng(calibration["camera_lon"], calibration["camera_lat"])
    assert np.hypot(placed[0] - east, placed[1] - north) < 0.05
    # the recording's map view shows the camera there too
    from topview.outputs.rerun_log import read_recording

    shown = read_recording(run / "recording.rrd")["/map/camera:GeoPoints:positions"].dropna().iloc[0]
    np.testing.assert_allclose(np.stack([np.asarray(v, float) for v in shown]).ravel(), [lat, lon], atol=1e-6)
    tracks = pd.read_parquet(run / "tracks.parquet")
    assert tracks["easting"].notna().mean() > 0.8
    np.testing.assert_allclose(tracks[["survey_x_m", "survey_y_m"]].dropna().to_numpy(),
                               tracks.loc[tracks["survey_x_m"].notna(), ["easting", "northing"]].to_numpy(), atol=0.05)
    assert main(["report", "--manifest", str(manifest), "--date", "2019-06-28", "--out", str(tmp_path / "rep")]) == 0
    gpkg = tmp_path / "rep" / "2019-06-28" / "00001.03601.gpkg"
    cams = pyogrio.read_dataframe(gpkg, layer="cameras")
    assert np.hypot(cams.geometry.x[0] - east, cams.geometry.y[0] - north) < 0.05  # where the survey put it
    obs = pyogrio.read_dataframe(gpkg, layer="observations")
    assert obs.crs.to_epsg() == 27700 and len(obs) > 50
    assert np.hypot(obs.geometry.x - east, obs.geometry.y - north).max() < 200
    area = pyogrio.read_dataframe(gpkg, layer="camera_areas").geometry.iloc[0]
    inside = shapely.contains_xy(area.buffer(1.0), obs.geometry.x.to_numpy(), obs.geometry.y.to_numpy())
    assert inside.mean() > 0.95, inside.mean()  # the seen ground and the road users on it: the same pose


def test_calibration_quality_of_a_camera_day():
    """The least confident clip, the largest stated scale error, the clips whose focal length was unstable, those
    whose speeds were often impossible, the median height and how far the clips' heights disagree, how fast the
    people walk (the clips' medians weighted by their walkers, from five walkers up); clips run
    without the geometry stage (no calibration.json) count for none of them."""
    from pathlib import Path

    from topview.daily import calibration_quality
    from topview.io.runs import RunRecord

    def run(calibration):
        return RunRecord(Path("."), "00001.03601", "clip", None, 25.0, calibration)

    runs = [run({"confidence": 0.8, "camera_height_m": 8.0, "stability": {"stable": True},
                 "focal_source": "60 deg field-of-view prior",
                 "speed_check": {"implausible_share": 0.3, "walkers": 6, "walking_mps": 1.0},
                 "scale_rel_error": 0.05, "along_road_rel_error": 0.3, "across_road_rel_error": 0.05}),
            run({"confidence": 0.3, "camera_height_m": 10.0, "stability": {"stable": False},
                 "focal_source": "road VP and vertical VP",
                 "speed_check": {"implausible_share": 0.01, "walkers": 2, "walking_mps": 2.0},
                 "scale_rel_error": 0.12, "along_road_rel_error": 0.2, "across_road_rel_error": 0.12,
                 "steady_view": {"start_frame": 0, "stop_frame": 159, "frames": 240, "moved_s": [[6.4, 6.4]]}}),
            run({"confidence": 0.5, "camera_height_m": 30.0, "scale_rel_error": None}), run({})]
    assert calibration_quality(runs) == {"calibration_confidence": 0.3, "scale_rel_error": 0.12,
                                         "along_road_rel_error": 0.3, "across_road_rel_error": 0.12,
                                         "unstable_focal_clips": 1, "prior_focal_clips": 1, "moved_clips": 1,
                                         "implausible_speed_clips": 1, "camera_height_m": 10.0,
                                         "camera_height_spread": 30.0 / 8.0,
                                         "walking_mps": (6 * 1.0 + 2 * 2.0) / 8}  # weighted by walkers
    assert calibration_quality([run({})]) == {"calibration_confidence": None, "scale_rel_error": None,
                                              "along_road_rel_error": None, "across_road_rel_error": None,
                                              "unstable_focal_clips": 0, "prior_focal_clips": 0, "moved_clips": 0,
                                              "implausible_speed_clips": 0, "camera_height_m": None,
                                              "camera_height_spread": None, "walking_mps": None}
    assert calibration_quality(runs[:1])["camera_height_spread"] is None  # one clip: nothing to disagree with
    assert calibration_quality(runs[1:2])["walking_mps"] is None  # two walkers say too little


def test_map_labels_of_neighbouring_cameras_do_not_overlap(tmp_path):
    """The day map labels its busiest cameras; five of the real night's cameras lie within 4 km of each other
    (BNG metres of TfL's own positions), a few points apart on a map of London, so labels put at fixed sides of
    their cameras overlapped each other and the markers. Each label must lie clear of the others, of every camera
    marker and inside the axes, with its leader line to its own camera."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from topview.outputs.report import _text_extent, label_cameras

    cams = pd.DataFrame({"camera_id": ["00001.07450", "00001.06592", "00001.07458", "00001.03601", "00001.03507",
                                       "00001.06600", "00001.09731"],
                         "easting": [529534.0, 529144.9, 529753.1, 531651.1, 533116.7, 525351.9, 520881.1],
                         "northing": [180612.3, 180402.1, 180896.0, 180399.6, 180148.4, 178838.3, 195275.9],
                         "events": [49, 17, 5, 11, 2, 1, 0]})
    fig, ax = plt.subplots(figsize=(9, 8), dpi=110)
    radius_pt = np.sqrt((30 + 400 * np.sqrt(cams["events"] / 49)) / np.pi)
    ax.scatter(cams["easting"], cams["northing"], s=np.pi * radius_pt ** 2)
    ax.set_xlim(503000, 559000)
    ax.set_ylim(155000, 204000)
    ax.set_aspect("equal")
    fig.tight_layout()
    top = cams.nlargest(5, "events")
    labels = label_cameras(ax, top[["easting", "northing"]].to_numpy(), top["camera_id"].tolist(),
                           cams[["easting", "northing"]].to_numpy(), radius_pt.to_numpy())
    renderer = fig.canvas.get_renderer()
    boxes = [_text_extent(a, renderer) for a in labels]  # the text, not its leader line
    assert [a.get_text() for a in labels] == top["camera_id"].tolist()
    assert [tuple(a.xy) for a in labels] == [tuple(p) for p in top[["easting", "northing"]].to_numpy()]
    for i in range(len(boxes)):
        for j in range(i):
            assert not boxes[i].overlaps(boxes[j]), (labels[i].get_text(), labels[j].get_text())
    frame = ax.get_window_extent(renderer)
    markers = ax.transData.transform(cams[["easting", "northing"]].to_numpy())
    for a, b in zip(labels, boxes):
        assert frame.x0 <= b.x0 and b.x1 <= frame.x1 and frame.y0 <= b.y0 and b.y1 <= frame.y1, a.get_text()
        nearest = np.clip(markers, [b.x0, b.y0], [b.x1, b.y1])
        clear = np.hypot(*(markers - nearest).T) >= radius_pt.to_numpy() * fig.dpi / 72
        assert clear.all(), (a.get_text(), cams["camera_id"][~clear].tolist())
    plt.close(fig)
