"""A camera's heading from a road bearing (the way the camera looks along the road, or a one-way road's traffic),
and the check of a heading against TfL's view text."""

import json

import numpy as np
import pandas as pd
import pytest
import yaml

from conftest import CLIP_03601, needs_data, needs_models
from topview.cli import main
from topview.geo.heading import (angle_between_deg, compass_bearing, compass_disagreement, heading_from_road_bearing,
                                 one_way_heading, traffic_directions, view_heading_from_road)
from topview.io.manifest import CalibrationOverride


def _obs(tracks: list[tuple[str, float, float, bool]]) -> pd.DataFrame:
    """One two-row track per (class, first y_m, last y_m, stationary)."""
    rows = [{"track_id": i, "class": c, "y_m": y, "stationary": s}
            for i, (c, y0, y1, s) in enumerate(tracks) for y in (y0, y1)]
    return pd.DataFrame(rows)


def test_view_bearing_heads_the_camera_whatever_the_traffic_does():
    # the road runs away from the camera at bearing 30, seen 10 deg right of the view: the view heads 20
    assert view_heading_from_road(30.0, 10.0) == pytest.approx(20.0)
    assert view_heading_from_road(5.0, 10.0) == pytest.approx(355.0)
    away = _obs([("car", 10, 40, False)] * 3)
    toward = _obs([("car", 40, 10, False)] * 3)
    for obs in (away, toward):
        heading, source, problem = heading_from_road_bearing(30.0, "view", 10.0, obs)
        assert heading == pytest.approx(20.0) and problem is None and "view along the road" in source


def test_traffic_directions_count_moving_vehicles_that_went_somewhere():
    obs = _obs([("car", 10, 30, False), ("bus", 12, 40, False), ("car", 50, 20, False),
                ("person", 30, 5, False), ("person", 31, 4, False),  # people walk both ways on a one-way street
                ("car", 20, 60, True),  # parked (the stationary flag wins)
                ("car", 20.0, 21.0, False),  # queue jitter under MIN_ALONG_M
                ("bicycle", 40, 15, False)])
    assert traffic_directions(obs) == (2, 2)
    assert traffic_directions(obs.iloc[:0]) == (0, 0)


def test_one_way_heading_needs_the_vehicles_to_agree():
    assert one_way_heading(30.0, 10.0, away=4, toward=0) == pytest.approx(20.0)  # traffic goes toward the VP
    assert one_way_heading(30.0, 10.0, away=0, toward=4) == pytest.approx(200.0)  # it comes toward the camera
    assert one_way_heading(30.0, 10.0, away=3, toward=1) == pytest.approx(20.0)  # 3 of 4: the share is met
    assert one_way_heading(30.0, 10.0, away=3, toward=2) is None  # 3 of 5: which way does the camera look?
    assert one_way_heading(30.0, 10.0, away=0, toward=0) is None
    # the whole answer for a clip: placed with a warning where a few go the other way, else none and why
    few_against = _obs([("car", 10, 40, False)] * 7 + [("car", 40, 10, False)] * 2)
    heading, source, problem = heading_from_road_bearing(30.0, "traffic", 10.0, few_against)
    assert heading == pytest.approx(20.0) and "7 away" in source and "2 of its 9" in problem
    both_ways = _obs([("car", 10, 40, False)] * 4 + [("car", 40, 10, False)] * 4)
    heading, _, problem = heading_from_road_bearing(30.0, "traffic", 10.0, both_ways)
    assert heading is None and "4 of its moving vehicles go away" in problem and "road_bearing_of: view" in problem
    heading, _, problem = heading_from_road_bearing(30.0, "traffic", 10.0, _obs([("car", 10, 10, True)]))
    assert heading is None and "no vehicle moved" in problem


def test_road_bearing_of_is_validated_and_defaults_to_the_view():
    assert CalibrationOverride(road_bearing_deg=10).road_bearing_of == "view"
    with pytest.raises(ValueError, match="road_bearing_of"):
        CalibrationOverride(road_bearing_deg=10, road_bearing_of="dominant")


# TfL's view texts (tfl_place_type_jamcam_2020.csv) read by eye: the camera's compass direction, or none
VIEW_TEXTS = [("South (Earls Court Road)", 180), ("East (twds Piccadilly Circus)", 90), ("SOUTH - Penton Rise", 180),
              ("West zoom - Wardour Street jct", 270), ("NORTH-Blackfriars Rd", 0), ("Kennington Oval - S\\/East", 135),
              ("Westfield Ave - North West", 315), ("Zoom NE - Clapham Park Road jct", 45), ("Facing West", 270),
              ("Putney Bridge Southside - Viewing North", 0), ("Seven Sisters Rd - S\\/ West", 225),
              ("defaultPresetName", None), ("Piccadilly Circus", None), ("Camden Rd N\\/B @ Lyme St", None),
              ("Gt West Rd E\\/B", None), ("1 (North Morden Road)", None), ("Croydon Underpass north-side", None),
              ("A12 East Cross Route\\/Benn St", None), ("Vauxhall Cross SW corner", None), ("New Cross", None),
              ("A40 Westway", None), ("", None)]


@pytest.mark.parametrize("text,bearing", VIEW_TEXTS)
def test_compass_word_of_tfl_view_texts(text, bearing):
    assert compass_bearing(text) == bearing


def test_a_heading_against_the_view_text():
    assert angle_between_deg([350, 10, 180], [10, 350, 0]).tolist() == pytest.approx([20, 20, 180])
    assert compass_disagreement(200.0, "South (Earls Court Road)") is None
    assert compass_disagreement(100.0, "South (Earls Court Road)") is None  # 80 deg: a coarse word, a moved preset
    said = compass_disagreement(10.0, "South (Earls Court Road)")
    assert "170 deg away" in said and "road_bearing_deg" in said
    assert compass_disagreement(10.0, "defaultPresetName") is None


@needs_data
@needs_models
def test_a_real_clip_is_placed_from_a_road_bearing_and_checked_against_its_view_text(tmp_path):
    """03601 (Blackfriars Rd, TfL: 'NORTH-Blackfriars Rd') given a road bearing: the heading is that bearing turned by
    the road yaw it measures, its road users land on the map around the camera, and a bearing given the wrong way
    round (south, where the view text says north) is reported."""
    if not CLIP_03601.exists():
        pytest.skip("real clip not available (../shared absent)")
    lat, lon = 51.5072, -0.10443
    for bearing, warned in ((5.0, False), (185.0, True)):
        manifest = tmp_path / f"m{bearing:g}.yaml"
        manifest.write_text(yaml.safe_dump({"cameras": [
            {"id": "00001.03601", "lat": lat, "lon": lon, "view": "NORTH-Blackfriars Rd",
             "calibration": {"road_bearing_deg": bearing}}]}))
        out = tmp_path / f"out{bearing:g}"
        assert main(["run", str(CLIP_03601), "--manifest", str(manifest), "--out", str(out), "--max-frames", "40",
                     "--no-rerun", "-q"]) == 0
        run = out / "00001.03601" / CLIP_03601.stem
        cal = json.loads((run / "calibration.json").read_text())
        assert cal["heading_deg"] == pytest.approx((bearing - cal["road_yaw_deg"]) % 360)
        assert "view along the road" in cal["heading_source"]
        tracks = pd.read_parquet(run / "tracks.parquet")
        from topview.geo import lonlat_to_bng
        e0, n0 = lonlat_to_bng(lon, lat)
        placed = tracks["easting"].notna()
        assert placed.mean() > 0.9
        d = np.hypot(tracks.loc[placed, "easting"] - e0, tracks.loc[placed, "northing"] - n0)
        assert (d < 200).all()
        warnings = json.loads((run / "run.json").read_text())["warnings"]
        assert any("TfL's view text 'NORTH-Blackfriars Rd'" in w for w in warnings) == warned, warnings
