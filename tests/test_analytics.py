"""Analytics against exact synthetic truth: proximity pairs and events, occupancy dwell, cleaning, tokens."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import shapely

from topview.analytics import clean_trajectories, occupancy_grid, proximity
from topview.analytics.camera_day import analyse_camera
from topview.analytics.proximity import hourly_counts
from topview.analytics.tokens import track_tokens
from topview.synth import GeoPose, make_scene, render_clip

FPS = 25.0


@pytest.fixture(scope="module")
def truth(tmp_path_factory):
    """A rendered scene with three planted walking pairs; positions straight from its ground truth."""
    scene = make_scene(21, frames=100, n_close_pairs=3)
    clip = render_clip(scene, tmp_path_factory.mktemp("prox"), GeoPose("90000.00021", "t", 51.51, -0.12, 30.0))
    objects = pd.read_parquet(clip.objects)
    info = json.loads(clip.truth_json.read_text())
    pos = pd.DataFrame({"t_s": objects["t_s"], "track_id": objects["object_id"], "class": objects["class"],
                        "x": objects["easting"], "y": objects["northing"], "frame": objects["frame"],
                        "bev_x": objects["bev_x_m"], "bev_y": objects["bev_y_m"]})
    return pos, info


def naive_pairs(pos: pd.DataFrame, threshold: float) -> pd.DataFrame:
    """Every pair of people at every frame by a self-merge: the obvious, slow, independent answer."""
    p = pos[pos["class"] == "person"]
    m = p.merge(p, on="frame", suffixes=("_a", "_b"))
    m = m[m["track_id_a"] < m["track_id_b"]]
    d = np.hypot(m["x_a"] - m["x_b"], m["y_a"] - m["y_b"])
    return m.assign(distance_m=d)[d < threshold]


def naive_events(pos: pd.DataFrame, threshold: float, gap_s: float, hysteresis: float = 0.5,
                 min_s: float = 0.0) -> int:
    """Runs of a pair's instants within threshold + hysteresis (gaps <= gap_s) holding one instant < threshold,
    whose instants under it span at least ``min_s`` (first to last, plus one frame)."""
    band = naive_pairs(pos, threshold + hysteresis)
    n = 0
    for _, g in band.groupby(["track_id_a", "track_id_b"]):
        g = g.sort_values("t_s_a")
        run = np.cumsum(np.r_[True, np.diff(g["t_s_a"].to_numpy()) > gap_s + 1e-9])
        under = (g["distance_m"] < threshold).to_numpy()
        for r in set(run[under]):
            t = g["t_s_a"].to_numpy()[under & (run == r)]
            n += t.max() - t.min() + 1 / FPS >= min_s - 1e-9
    return n


@pytest.mark.parametrize("threshold", [1.0, 2.0, 3.5])
def test_proximity_pairs_and_events_equal_the_truth_exactly(truth, threshold):
    pos, _ = truth
    result = proximity(pos, threshold_m=threshold)
    expected = naive_pairs(pos, threshold)
    got = set(zip(result.pairs["t_s"].round(6), result.pairs["track_a"], result.pairs["track_b"]))
    want = set(zip(expected["t_s_a"].round(6), expected["track_id_a"], expected["track_id_b"]))
    assert len(got) == len(result.pairs)  # no duplicates
    assert got == want and len(want) > 0
    assert len(result.events) == naive_events(pos, threshold, 1.0, min_s=0.2)  # the default shortest event
    every = proximity(pos, threshold_m=threshold, min_event_s=0.0).events
    assert len(every) == naive_events(pos, threshold, 1.0) >= len(result.events)
    assert every["instants"].sum() == len(expected)
    assert (result.events["min_distance_m"] < threshold).all()


def test_planted_pairs_are_found_with_their_gap(truth):
    pos, info = truth
    result = proximity(pos, threshold_m=2.0)
    ev = result.events.set_index(["track_a", "track_b"])
    seen = set(zip(pos["track_id"], pos["frame"]))
    for pair in info["close_pairs"]:
        a, b = sorted((pair["a"], pair["b"]))
        together = [f for f in range(100) if (a, f) in seen and (b, f) in seen]
        if not together:
            continue
        assert (a, b) in ev.index, f"planted pair {a}-{b} (gap {pair['gap_m']:.2f} m) not found"
        row = ev.loc[[(a, b)]]
        # side by side at the same speed: the ground distance is the planted lateral gap
        assert row["min_distance_m"].min() == pytest.approx(pair["gap_m"], abs=1e-6)
        assert row["instants"].sum() == len(together)


def test_hourly_counts_add_up(truth):
    pos, _ = truth
    result = proximity(pos)
    hourly = hourly_counts(pos, result)
    assert hourly["pair_instants"].sum() == len(result.pairs)
    assert hourly["contact_events"].sum() == len(result.events)
    exposed = set(result.pairs["track_a"]) | set(result.pairs["track_b"])
    assert hourly["people_exposed"].sum() == len(exposed)  # one hour here
    assert hourly["people_observed"].sum() == pos.loc[pos["class"] == "person", "track_id"].nunique()


def test_contact_events_shorter_than_the_minimum_are_flicker_and_not_counted():
    """Two people within 2 m for 3 frames (0.12 s) make no event at the default 0.2 s, a pair within 2 m for 10
    frames (0.4 s) makes one; every pair-instant counts either way, and ``min_event_s=0`` counts both events."""
    t = np.arange(20) / FPS
    near_briefly = np.where((t >= 0.2) & (t < 0.32), 1.5, 4.0)  # 3 frames at 1.5 m, else 4 m apart
    near_longer = np.where((t >= 0.2) & (t < 0.6), 1.0, 4.0)  # 10 frames at 1 m
    pos = pd.DataFrame({"t_s": np.tile(t, 4), "track_id": np.repeat([1, 2, 3, 4], 20), "class": "person",
                        "x": np.r_[np.zeros(20), near_briefly, np.full(20, 100.0), 100 + near_longer], "y": 0.0})
    result = proximity(pos)
    assert len(result.pairs) == 13
    assert result.events[["track_a", "track_b"]].values.tolist() == [[3, 4]]
    assert result.events["duration_s"].iloc[0] == pytest.approx(0.4)
    assert len(proximity(pos, min_event_s=0.0).events) == 2
    assert len(proximity(pos, min_event_s=0.5).events) == 0


def test_the_counts_range_is_the_count_of_the_same_road_users_at_the_scales_the_stated_error_allows(truth):
    """A stated distance error e turns into the counts were every distance exp(-e) or exp(+e) times the
    measured one: exactly the counts of the positions scaled so. Two pairs 1.8 and 2.3 m apart for 0.4 s, with
    e = 0.2 (1.64-2.44 m): none, one and two contact events."""
    from topview.analytics.proximity import counts_within_scale_error

    t = np.arange(10) / FPS
    pos = pd.DataFrame({"t_s": np.tile(t, 4), "track_id": np.repeat([1, 2, 3, 4], 10), "class": "person",
                        "x": np.r_[np.zeros(10), np.full(10, 1.8), np.full(10, 100.0), np.full(10, 102.3)], "y": 0.0})
    ranged = counts_within_scale_error(pos, 0.2)
    assert len(proximity(pos).events) == 1
    assert (ranged["contact_events_low"], ranged["contact_events_high"]) == (0, 2)
    assert (ranged["pair_instants_low"], ranged["pair_instants_high"]) == (0, 20)
    assert set(counts_within_scale_error(pos, None).values()) == {None}  # a scale that states no error
    real, _ = truth
    e = 0.25
    ranged = counts_within_scale_error(real, e)
    for bound, factor in (("low", np.exp(e)), ("high", np.exp(-e))):
        scaled = proximity(real.assign(x=real["x"] * factor, y=real["y"] * factor))
        assert ranged[f"contact_events_{bound}"] == len(scaled.events)
        assert ranged[f"pair_instants_{bound}"] == len(scaled.pairs)
    nominal = proximity(real)
    assert ranged["pair_instants_low"] < len(nominal.pairs) < ranged["pair_instants_high"]


def test_a_cameras_layer_carries_its_counts_range_typed_whatever_it_states(truth, tmp_path):
    """The cameras layer gives the range under the larger of the along- and across-road errors; a camera that
    states none (surveyed) has null ranges and errors, still integer and real fields in its GeoPackage."""
    import pyogrio

    from topview.analytics.proximity import counts_within_scale_error
    from topview.outputs.geopackage import write_geopackage

    from topview.analytics.camera_day import AnalyticsConfig

    pos, _ = truth
    raw = AnalyticsConfig(clean=False)  # the positions as given, to count them alike here
    stated = analyse_camera(pos, "90000.00021", camera={"along_road_rel_error": 0.3, "across_road_rel_error": 0.1},
                            config=raw)
    expected = counts_within_scale_error(pos.assign(camera_id="90000.00021"), 0.3)
    assert {k: stated.summary[k] for k in expected} == expected
    low, high = stated.summary["contact_events_low"], stated.summary["contact_events_high"]
    assert low <= stated.summary["contact_events"] <= high and low < high
    none = analyse_camera(pos, "90000.00021")
    assert none.summary["contact_events_low"] is None and none.summary["scale_rel_error"] is None
    path = write_geopackage(tmp_path / "c.gpkg", {"cameras": none.layers["cameras"]})
    info = pyogrio.read_info(path, layer="cameras")
    types = dict(zip(info["fields"], info["dtypes"]))
    assert types["contact_events_low"] == "int64" and types["scale_rel_error"] == "float64", types


def test_hourly_buckets_follow_utc_time():
    t = np.array([3590.0, 3595.0, 3605.0, 3610.0])  # two instants either side of 01:00
    pos = pd.DataFrame({"t_s": np.repeat(t, 2), "track_id": np.tile([1, 2], 4), "class": "person",
                        "x": np.tile([0.0, 1.0], 4), "y": 0.0})
    result = proximity(pos, event_gap_s=1.0)  # 5 s apart: four separate events
    hourly = hourly_counts(pos, result).set_index("hour_start_utc")
    assert list(hourly["pair_instants"]) == [2, 2]
    assert list(hourly["contact_events"]) == [2, 2]
    assert list(hourly.index.hour) == [0, 1]


def test_occupancy_dwell_equals_tracked_time_and_cells_align(truth):
    pos, _ = truth
    occ = occupancy_grid(pos, cell_m=1.0)
    period = 1 / FPS
    # tracks here are continuous (one row per frame while visible); tracked time = span + one period,
    # minus the gaps over 2 s, where the road user was not seen
    g = pos.sort_values(["track_id", "t_s"])
    steps = g.groupby("track_id")["t_s"].diff()
    lost = steps[steps > 2.0].sum()
    spans = g.groupby("track_id")["t_s"].agg(lambda t: t.max() - t.min() + period).sum()
    assert occ["dwell_s"].sum() == pytest.approx(spans - lost, rel=1e-9)
    assert occ["observations"].sum() == len(pos)
    for cls, dwell in occ.groupby("class")["dwell_s"].sum().items():
        sub = g[g["class"] == cls]
        assert dwell == pytest.approx(sub.groupby("track_id")["t_s"].agg(
            lambda t: t.max() - t.min() + period).sum() - steps[(steps > 2.0) & (g["class"] == cls)].sum())
    assert np.allclose(occ["cell_x"] % 1.0, 0) and np.allclose(occ["cell_y"] % 1.0, 0)
    # every observation lies in its cell
    one = occ.iloc[0]
    inside = pos[(pos["x"] >= one["cell_x"]) & (pos["x"] < one["cell_x"] + 1) & (pos["y"] >= one["cell_y"])
                 & (pos["y"] < one["cell_y"] + 1) & (pos["class"] == one["class"])]
    assert len(inside) >= one["observations"]
    # distinct tracks per cell never exceed observations; at 2 m cells the count of cells drops
    assert (occ["tracks"] <= occ["observations"]).all()
    assert len(occupancy_grid(pos, cell_m=2.0)) < len(occ)


def test_occupancy_keeps_only_cells_in_the_visible_area(truth):
    pos, _ = truth
    x0 = float(pos["x"].median())
    area = shapely.box(x0, pos["y"].min() - 10, pos["x"].max() + 10, pos["y"].max() + 10)
    occ = occupancy_grid(pos.assign(camera_id="c"), 1.0, {"c": area})
    assert (occ["cell_x"] + 0.5 > x0).all()
    assert 0 < len(occ) < len(occupancy_grid(pos, 1.0))


def test_stationary_and_moving_split(truth):
    pos, _ = truth
    occ = occupancy_grid(pos)
    people = occ[occ["class"] == "person"].groupby("state")["dwell_s"].sum()
    # the scene has standing groups and walking pairs: both states appear for people, cars only move
    assert people.get("stationary", 0) > 0 and people.get("moving", 0) > 0
    assert (occ.loc[occ["class"] == "car", "state"] == "moving").all()


def test_a_stationary_row_without_a_speed_is_not_given_one_from_its_positions():
    """A missing speed is filled from the positions (sources without speeds), except on a row the pipeline flagged
    stationary (its box stood still in the image): a parked car whose edge-cut box's fitted position slides 0.1 m a
    frame would read 2.5 m/s there, against its own flag (the real 12-clip night had 59 such rows at 0.8-4.4 m/s).
    The moving rows' gaps are filled."""
    from topview.analytics.kinematics import with_motion

    t = np.arange(50) / 25.0
    pos = pd.DataFrame({"t_s": t, "track_id": 1, "class": "car", "x": 0.0, "y": 0.1 * np.arange(50),
                        "speed_mps": np.nan, "stationary": np.arange(50) < 25})
    pos.loc[40, "speed_mps"] = 3.0
    out = with_motion(pos)
    assert out.loc[out["stationary"], "speed_mps"].isna().all()
    moving = out[~out["stationary"]]
    assert moving["speed_mps"].notna().all() and moving["speed_mps"].iloc[15] == 3.0


def _fragmented(pos: pd.DataFrame):
    """Damage true tracks like a tracker would: cut gaps (new ids), a spike, a short spurious track."""
    cars = pos[pos["class"] == "car"]
    victim = cars["track_id"].value_counts().index[0]
    rows = pos.index[pos["track_id"] == victim]
    t = pos.loc[rows, "t_s"]
    damaged = pos.copy()
    cut = (t > t.min() + 1.0) & (t < t.min() + 1.6)  # 0.6 s unseen
    damaged = damaged.drop(rows[cut.to_numpy()])
    after = damaged.index[(damaged["track_id"] == victim) & (damaged["t_s"] >= t.min() + 1.6)]
    damaged.loc[after, "track_id"] = 9001
    spike = damaged.index[damaged["track_id"] == victim][5]
    damaged.loc[spike, "x"] += 25.0
    ghost = pd.DataFrame({"t_s": [0.0, 0.04], "track_id": 9002, "class": "car", "x": pos["x"].mean(),
                          "y": pos["y"].mean(), "frame": [0, 1]})
    return pd.concat([damaged, ghost], ignore_index=True), victim


def test_cleaning_rejoins_fragments_drops_spikes_and_ghosts(truth):
    pos, _ = truth
    damaged, victim = _fragmented(pos)
    cleaned, report = clean_trajectories(damaged)
    assert report.stitches >= 1 and report.spikes_dropped >= 1 and report.short_tracks_dropped >= 1
    joined = cleaned.groupby("track_id")["source_track_id"].agg(set)
    assert any(s == {victim, 9001} for s in joined), "the two fragments of one car are one track again"
    # the 0.6 s gap (14 frames) and the dropped spike are filled back, on the car's straight path
    rejoined = cleaned[cleaned["track_id"] == joined[joined == {victim, 9001}].index[0]].sort_values("t_s")
    assert np.diff(rejoined["t_s"]).max() < 1 / FPS + 1e-6
    assert report.filled_observations >= 15 and rejoined["filled"].sum() == 15
    truth_xy = pos[pos["track_id"] == victim].set_index("frame")[["x", "y"]]
    filled = rejoined[rejoined["filled"]].set_index("frame")[["x", "y"]]
    assert np.hypot(*(filled - truth_xy.loc[filled.index]).to_numpy().T).max() < 0.3
    assert 9002 not in set(cleaned["source_track_id"])
    # nothing else was merged: every cleaned track is one true object
    assert all(len(s) == 1 or s == {victim, 9001} for s in joined)
    assert cleaned["track_id"].nunique() == pos["track_id"].nunique()


def test_a_person_lost_behind_another_is_stitched_despite_the_run_away_foot_point():
    """Walking at 1.2 m/s, lost for 1.5 s; over the last 0.4 s before the loss the foot point runs off the path at
    6 m/s (the box shrinking from below), as it did on the synthetic crowds. Predicting from the trimmed end
    stitches the two fragments; predicting from the run-away end (``stitch_trim_s=0``) cannot."""
    from topview.analytics.clean import CleaningConfig

    t = np.arange(0, 8, 0.04)
    x = 1.2 * t
    y = np.where((t >= 3.6) & (t < 4.0), 6.0 * (t - 3.6), 0.0)  # the run-away, up to 2.4 m off
    seen = (t < 4.0) | (t >= 5.5)
    pos = pd.DataFrame({"t_s": t, "class": "person", "x": x, "y": y, "track_id": np.where(t < 4.0, 1, 2)})[seen]
    cleaned, report = clean_trajectories(pos)
    assert report.stitches == 1 and cleaned["track_id"].nunique() == 1
    _, untrimmed = clean_trajectories(pos, CleaningConfig(stitch_trim_s=0.0))
    assert untrimmed.stitches == 0


def test_cleaning_splits_an_identity_swap():
    t = np.arange(0, 6, 0.04)
    # two cars driving toward each other; at t = 3 s the tracker swaps their ids
    a = pd.DataFrame({"t_s": t, "class": "car", "x": -30 + 10 * t, "y": 0.0})
    b = pd.DataFrame({"t_s": t, "class": "car", "x": 30 - 10 * t, "y": 3.0})
    a["track_id"] = np.where(t < 3, 1, 2)
    b["track_id"] = np.where(t < 3, 2, 1)
    cleaned, report = clean_trajectories(pd.concat([a, b], ignore_index=True))
    assert report.jump_splits + report.reversal_splits >= 2
    # afterwards each track moves one way only
    vx = cleaned.sort_values("t_s").groupby("track_id")["x"].apply(lambda x: np.sign(np.diff(x.to_numpy())))
    assert all(len(set(v)) == 1 for v in vx)


def test_a_bobbing_foot_point_alone_is_not_an_identity_swap():
    """Two queued cars 100 m apart whose box bottoms bob back and forth (+-3 m, every 2 s: each is hidden and shown
    by the car in front) reverse at speed, but no other track reverses beside them: no split. With the partner
    allowed anywhere, the two would count as each other's swap partner and be cut."""
    from topview.analytics.clean import CleaningConfig

    t = np.arange(0, 8, 0.04)
    bob = 3.0 * np.sin(np.pi * t)
    pos = pd.concat([pd.DataFrame({"t_s": t, "class": "car", "x": bob, "y": 20.0, "track_id": 1}),
                     pd.DataFrame({"t_s": t, "class": "car", "x": 100 + bob, "y": 20.0, "track_id": 2})])
    cleaned, report = clean_trajectories(pos)
    assert report.reversal_splits == 0 and cleaned["track_id"].nunique() == 2
    _, anywhere = clean_trajectories(pos, CleaningConfig(swap_partner_m=1e3, swap_partner_s=10.0))
    assert anywhere.reversal_splits >= 2


def test_track_tokens_length_time_and_geometry(truth):
    pos, _ = truth
    tracks = track_tokens(pos)
    assert len(tracks) == pos["track_id"].nunique()
    assert tracks.crs.to_epsg() == 27700
    assert (tracks.geometry.geom_type == "LineString").all()
    # walking pairs: ~1.0-1.4 m/s; cars several m/s; standing people ~0
    pair_ids = pos.loc[pos["class"] == "person"].groupby("track_id")["x"].std()
    walkers = tracks[tracks["track_id"].isin(pair_ids[pair_ids > 0.2].index)]
    assert walkers["mean_speed_mps"].between(0.8, 1.8).all()
    span = pos.groupby("track_id")["t_s"].agg(lambda s: s.max() - s.min() + 1 / FPS)
    assert np.allclose(tracks.set_index("track_id")["tracked_s"].sort_index(), span.sort_index(), atol=1e-6)


def test_camera_day_layers_are_consistent(truth):
    pos, _ = truth
    result = analyse_camera(pos, "90000.00021")
    layers = result.layers
    assert set(layers) == {"cameras", "camera_areas", "observations", "tracks", "occupancy", "proximity_events",
                           "camera_hourly"}
    assert len(layers["proximity_events"]) == result.summary["contact_events"] == \
        layers["camera_hourly"]["contact_events"].sum()
    assert layers["occupancy"]["dwell_s"].sum() == pytest.approx(layers["tracks"]["tracked_s"].sum(), rel=1e-6)
    assert layers["cameras"]["attribution"].iloc[0] == "Powered by TfL Open Data"


def test_road_users_are_counted_per_class_as_the_scene_holds_them(truth):
    """The cameras layer and the hourly counts give each class's distinct road users: on exact positions (no
    detector, cleaning on), as many as the renderer drew of each class."""
    from topview.analytics.counts import OBSERVED_FIELDS

    pos, _ = truth
    result = analyse_camera(pos, "90000.00021")
    drawn = pos.groupby("class")["track_id"].nunique()
    for cls, field in OBSERVED_FIELDS.items():
        assert result.summary[field] == drawn.get(cls, 0), cls
        assert result.layers["cameras"][field].iloc[0] == drawn.get(cls, 0)
    assert result.summary["cars_observed"] > 0 and result.summary["people_observed"] == drawn["person"]
    # one clip inside one hour: the hour holds them all
    hourly = result.layers["camera_hourly"]
    assert len(hourly) == 1 and hourly["cars_observed"].iloc[0] == drawn["car"]


def test_hourly_road_user_counts_count_a_road_user_in_every_hour_it_is_seen():
    """Two cameras, two hours: a car seen either side of 10:00 counts in both hours; a car's id that two cameras
    both use is two cars; an hour with vehicles and no people gets zero contacts, not a missing row."""
    from datetime import datetime, timezone

    from topview.analytics.camera_day import with_observed
    from topview.analytics.counts import hourly_observed, observed_by_class

    origin = datetime(2026, 6, 1, tzinfo=timezone.utc)
    t = 10 * 3600.0
    pos = pd.DataFrame({"camera_id": ["a", "a", "a", "a", "b", "b"], "track_id": [1, 1, 2, 3, 1, 1],
                        "class": ["car", "car", "bus", "person", "car", "car"],
                        "t_s": [t - 1, t + 1, t - 5, t - 5, t - 2, t - 1]})
    hourly = hourly_observed(pos, origin).set_index(["camera_id", "hour_start_utc"])
    nine, ten = (pd.Timestamp(origin) + pd.Timedelta(hours=h) for h in (9, 10))
    assert hourly.loc[("a", nine), "cars_observed"] == 1 and hourly.loc[("a", ten), "cars_observed"] == 1
    assert hourly.loc[("a", nine), "buses_observed"] == 1 and hourly.loc[("a", ten), "buses_observed"] == 0
    assert hourly.loc[("b", nine), "cars_observed"] == 1 and ("b", ten) not in hourly.index
    assert observed_by_class(pos) == {"cars_observed": 2, "buses_observed": 1, "trucks_observed": 0,
                                      "motorcycles_observed": 0, "bicycles_observed": 0}
    no_people = hourly_counts(pos[pos["class"] != "person"], proximity(pos[pos["class"] == "nobody"], 2.0), origin)
    merged = with_observed(no_people, hourly_observed(pos, origin))
    assert len(merged) == 3 and (merged["contact_events"] == 0).all() and (merged["people_observed"] == 0).all()
    assert merged["cars_observed"].sum() == 3 and merged["pair_instants"].dtype == np.int64


def test_a_camera_without_a_heading_counts_the_same_contacts_in_its_own_metres(truth):
    """The same road users in the camera's BEV metres (no heading to put them on the grid) give the same
    contacts, hourly counts and cleaning as on the national grid; only the layers that need the map are left
    out, and the events sit at the camera with their BEV midpoints kept."""
    pos, _ = truth
    on = analyse_camera(pos, "90000.00021", camera={"easting": 530000.0, "northing": 180000.0})
    bev = pos.assign(x=pos["bev_x"], y=pos["bev_y"])
    off = analyse_camera(bev, "90000.00021", camera={"easting": 530000.0, "northing": 180000.0}, on_map=False)
    counts = ["observations", "tracks", "people_observed", "pair_instants", "contact_events", "people_exposed"]
    assert on.summary["contact_events"] > 0
    assert {k: off.summary[k] for k in counts} == {k: on.summary[k] for k in counts}
    assert off.summary["on_map"] is False and on.summary["on_map"] is True
    pd.testing.assert_frame_equal(off.hourly, on.hourly)
    assert set(off.layers) == {"cameras", "proximity_events", "camera_hourly"}
    ev_on, ev_off = on.layers["proximity_events"], off.layers["proximity_events"]
    assert np.allclose(np.sort(ev_off["min_distance_m"]), np.sort(ev_on["min_distance_m"]))
    assert (ev_off.geometry.x == 530000.0).all() and (ev_off.geometry.y == 180000.0).all()
    assert ev_off["bev_mid_x_m"].abs().max() < 200  # metres from the camera, not grid coordinates
    with pytest.raises(ValueError, match="easting and northing"):
        analyse_camera(bev, "90000.00021", on_map=False)  # nowhere to put it


def test_a_camera_that_saw_no_one_has_its_vehicles_hours_and_no_contacts(truth):
    pos, _ = truth
    cars = pos[pos["class"] != "person"]
    result = analyse_camera(cars, "90000.00021")
    assert result.summary["people_observed"] == 0 and result.summary["contact_events"] == 0
    assert len(result.hourly) == 1  # the hour its vehicles were seen in, with no people and no contacts
    row = result.hourly.iloc[0]
    assert row["people_observed"] == row["pair_instants"] == row["contact_events"] == 0 and row["person_s"] == 0
    assert row["cars_observed"] == cars.loc[cars["class"] == "car", "track_id"].nunique() > 0


@pytest.mark.skipif(not (Path(__file__).resolve().parent.parent.parent / "shared/data/opentraj_eth").is_dir(),
                    reason="../shared/data/opentraj_eth absent")
@pytest.mark.parametrize("seq", ["seq_eth", "seq_hotel"])
def test_eth_counts_exact_on_world_tracks_and_close_through_the_image(seq):
    """On ETH/BIWI's annotated world tracks our counts equal the naive ones; the same tracks seen as noisy foot
    points in the image (2 px, 10% missed) and mapped back give pair-instants within 5% once cleaned."""
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "pipelines"))
    from evaluate_proximity import eth_tracks, seen_by_pipeline

    root = Path(__file__).resolve().parent.parent.parent / "shared/data/opentraj_eth" / seq
    pos, H_xy, size = eth_tracks(root)
    pos = pos.assign(frame=np.round(pos["t_s"] * 1e6).astype(np.int64))  # one instant per annotated time
    truth = naive_pairs(pos, 2.0)
    ours = proximity(pos, 2.0)
    assert len(ours.pairs) == len(truth) > 1000
    seen = seen_by_pipeline(pos, H_xy, size, 2.0, 0.1, np.random.default_rng(0))
    cleaned, _ = clean_trajectories(seen)
    got = len(proximity(cleaned, 2.0).pairs)
    assert abs(got - len(truth)) / len(truth) < 0.05, (got, len(truth))
    assert len(proximity(seen, 2.0).pairs) < 0.9 * len(truth)  # uncleaned, the missed instants are lost
