"""Who comes within a threshold (default 2 m) of whom, at each instant, and for how long.

Pair-instants come from one KD-tree query over all observations at once: each instant (camera, time) is lifted
to its own height ``z = instant x (2 x threshold)`` so points of different instants are never within range. Pairs
then join into contact events by sorting (pair, time) and cutting where the gap exceeds ``event_gap_s``; an event
shorter than ``min_event_s`` is position flicker, not a contact, and is not counted.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime, timezone

import numpy as np
import pandas as pd
from scipy.spatial import cKDTree

from topview.analytics.kinematics import dwell_weights, pack_codes, sample_period_s, sort_tracks, track_key

EPOCH = datetime(1970, 1, 1, tzinfo=timezone.utc)
#: the shortest contact event counted (s; one instant lasts one sample period). Shorter ones are flicker: where
#: positions are off by about the spacing of a crowd (0.5-1.5 m), who is within 2 m of whom changes from frame to
#: frame. On the 6 synthetic clips of ``pipelines/evaluate_proximity.py`` (25 fps), events of under 0.2 s were 16
#: of the pipeline's 130 and 1 of the truth's 100; at 2.5 Hz (ETH) a single instant already lasts 0.4 s
MIN_EVENT_S = 0.2
PAIR_COLUMNS = ["camera_id", "t_s", "track_a", "track_b", "class_a", "class_b", "distance_m", "mid_x", "mid_y"]
EVENT_COLUMNS = ["camera_id", "event_id", "track_a", "track_b", "class_a", "class_b", "start_s", "end_s",
                 "duration_s", "instants", "min_distance_m", "mid_x", "mid_y"]


@dataclass
class ProximityResult:
    pairs: pd.DataFrame  # one row per pair and instant
    events: pd.DataFrame  # one row per contact event
    period_s: float


def _instants(df: pd.DataFrame) -> np.ndarray:
    """An int per (camera, instant); times equal to the microsecond are one instant."""
    t_us = np.round(df["t_s"].to_numpy(float) * 1e6).astype(np.int64)
    if "camera_id" in df:
        return pack_codes(df["camera_id"], t_us)
    return pd.factorize(t_us)[0]


def proximity_pairs(pos: pd.DataFrame, threshold_m: float = 2.0, classes: tuple[str, ...] = ("person",)
                    ) -> pd.DataFrame:
    """Pairs of road users of ``classes`` closer than ``threshold_m`` (strictly) at the same instant.

    ``track_a < track_b``; distance and the pair's midpoint are in the input's metres. (``pairs_within`` with a
    wider radius gives the hysteresis band events use.)
    """
    df = pos[pos["class"].isin(classes)].reset_index(drop=True)
    if len(df) < 2:
        return pd.DataFrame(columns=PAIR_COLUMNS)
    inst = _instants(df)
    xyz = np.column_stack([df["x"].to_numpy(float), df["y"].to_numpy(float), inst * (2.0 * threshold_m + 1.0)])
    ok = np.isfinite(xyz).all(1)
    idx = np.flatnonzero(ok)
    pairs = cKDTree(xyz[ok]).query_pairs(threshold_m, output_type="ndarray")
    i, j = idx[pairs[:, 0]], idx[pairs[:, 1]]
    x, y = df["x"].to_numpy(float), df["y"].to_numpy(float)
    dist = np.hypot(x[i] - x[j], y[i] - y[j])
    tid = df["track_id"].to_numpy()
    keep = (dist < threshold_m) & (inst[i] == inst[j]) & (tid[i] != tid[j])
    i, j, dist = i[keep], j[keep], dist[keep]
    swap = tid[i] > tid[j]
    i, j = np.where(swap, j, i), np.where(swap, i, j)
    cls = df["class"].to_numpy()
    out = pd.DataFrame({
        "camera_id": df["camera_id"].to_numpy()[i] if "camera_id" in df else "",
        "t_s": df["t_s"].to_numpy(float)[i], "track_a": tid[i], "track_b": tid[j],
        "class_a": cls[i], "class_b": cls[j], "distance_m": dist,
        "mid_x": (x[i] + x[j]) / 2, "mid_y": (y[i] + y[j]) / 2})
    return out.sort_values(["camera_id", "track_a", "track_b", "t_s"], kind="stable").reset_index(drop=True)


def contact_events(pairs: pd.DataFrame, period_s: float, event_gap_s: float = 1.0, threshold_m: float | None = None,
                   min_event_s: float = 0.0) -> pd.DataFrame:
    """Join a pair's instants into events; a gap longer than ``event_gap_s`` starts a new one.

    With ``threshold_m`` and ``pairs`` found with a wider radius (hysteresis), the pair's instants within the wider
    band keep an event going, so two people hovering around the threshold make one event, not many; an event
    needs at least one instant under the threshold, and its start, end, instants and minimum distance count only
    those. ``duration_s = end - start + period`` (one instant lasts one sample period); events shorter than
    ``min_event_s`` are dropped; the midpoint is where the two were closest.
    """
    if pairs.empty:
        return pd.DataFrame(columns=EVENT_COLUMNS)
    p = pairs.sort_values(["camera_id", "track_a", "track_b", "t_s"], kind="stable").reset_index(drop=True)
    same_pair = (p["camera_id"].eq(p["camera_id"].shift()) & p["track_a"].eq(p["track_a"].shift())
                 & p["track_b"].eq(p["track_b"].shift())).to_numpy()
    gap = p["t_s"].diff().to_numpy()
    new = ~same_pair | (gap > event_gap_s + 1e-9)
    p["event_id"] = np.cumsum(new)
    if threshold_m is not None:
        p = p[p["distance_m"] < threshold_m]
        if p.empty:
            return pd.DataFrame(columns=EVENT_COLUMNS)
    g = p.groupby("event_id", sort=True)
    closest = p.loc[g["distance_m"].idxmin()].set_index("event_id")
    ev = g.agg(camera_id=("camera_id", "first"), track_a=("track_a", "first"), track_b=("track_b", "first"),
               class_a=("class_a", "first"), class_b=("class_b", "first"), start_s=("t_s", "min"),
               end_s=("t_s", "max"), instants=("t_s", "size"), min_distance_m=("distance_m", "min"))
    ev["duration_s"] = ev["end_s"] - ev["start_s"] + period_s
    ev["mid_x"], ev["mid_y"] = closest["mid_x"], closest["mid_y"]
    ev = ev[ev["duration_s"] >= min_event_s - 1e-9].reset_index(drop=True)
    ev["event_id"] = np.arange(1, len(ev) + 1)
    return ev[EVENT_COLUMNS]


def proximity(pos: pd.DataFrame, threshold_m: float = 2.0, classes: tuple[str, ...] = ("person",),
              event_gap_s: float = 1.0, hysteresis_m: float = 0.5, min_event_s: float = MIN_EVENT_S
              ) -> ProximityResult:
    """Pair-instants under ``threshold_m`` and contact events (kept going while within threshold + hysteresis,
    counted when they last ``min_event_s``). Every pair-instant counts, whether or not its event does."""
    period = sample_period_s(pos) if len(pos) else 1.0
    band = proximity_pairs(pos, threshold_m + hysteresis_m, classes)
    pairs = band[band["distance_m"] < threshold_m].reset_index(drop=True)
    return ProximityResult(pairs, contact_events(band, period, event_gap_s, threshold_m, min_event_s), period)


def counts_within_scale_error(pos: pd.DataFrame, rel_error: float | None, threshold_m: float = 2.0,
                              classes: tuple[str, ...] = ("person",), event_gap_s: float = 1.0,
                              hysteresis_m: float = 0.5, min_event_s: float = MIN_EVENT_S) -> dict:
    """Pair-instants and contact events as :func:`proximity` counts them, were every distance ``exp(rel_error)``
    times shorter or longer than measured: a camera's stated scale error (a log standard error) turned into the
    range of its counts. Measured distances d are the true ones times a scale s, so the true contacts under the
    threshold are those measured under ``threshold x s``: the low count takes ``threshold x exp(-rel_error)``,
    the high one ``threshold x exp(+rel_error)`` (the hysteresis scaled alike). None for a scale that states no
    error (a survey, paper mode, a default height)."""
    keys = ("pair_instants_low", "pair_instants_high", "contact_events_low", "contact_events_high")
    if rel_error is None or not np.isfinite(rel_error):
        return dict.fromkeys(keys)
    out = {}
    for bound, factor in (("low", np.exp(-rel_error)), ("high", np.exp(rel_error))):
        r = proximity(pos, threshold_m * factor, classes, event_gap_s, hysteresis_m * factor, min_event_s)
        out[f"pair_instants_{bound}"], out[f"contact_events_{bound}"] = len(r.pairs), len(r.events)
    return {k: out[k] for k in keys}


def utc_hours(t_s, origin_utc: datetime = EPOCH) -> np.ndarray:
    """Clock hours (UTC, counted from :data:`EPOCH`) of times ``t_s`` counted from ``origin_utc``."""
    offset = (pd.Timestamp(origin_utc) - pd.Timestamp(EPOCH)).total_seconds()
    return (np.floor((np.asarray(t_s, float) + offset) / 3600.0)).astype(np.int64)


def hourly_counts(pos: pd.DataFrame, result: ProximityResult, origin_utc: datetime = EPOCH,
                  classes: tuple[str, ...] = ("person",)) -> pd.DataFrame:
    """Per camera and UTC hour: pair-instants, contact events (by start), distinct people exposed, and the
    denominators: distinct people observed and person-seconds tracked."""
    people = sort_tracks(pos[pos["class"].isin(classes)])
    if "camera_id" not in people:
        people = people.assign(camera_id="")
    people = people.assign(hour=utc_hours(people["t_s"], origin_utc), w=dwell_weights(people, result.period_s),
                           key=track_key(people))
    base = people.groupby(["camera_id", "hour"]).agg(people_observed=("key", "nunique"), person_s=("w", "sum"))
    pairs, events = result.pairs.assign(hour=utc_hours(result.pairs["t_s"], origin_utc)), result.events.assign(
        hour=utc_hours(result.events["start_s"], origin_utc))
    pi = pairs.groupby(["camera_id", "hour"]).size().rename("pair_instants")
    ev = events.groupby(["camera_id", "hour"]).size().rename("contact_events")
    ids = pd.concat([pairs[["camera_id", "hour", "track_a"]].rename(columns={"track_a": "id"}),
                     pairs[["camera_id", "hour", "track_b"]].rename(columns={"track_b": "id"})])
    ex = ids.groupby(["camera_id", "hour"])["id"].nunique().rename("people_exposed")
    out = base.join([pi, ev, ex], how="outer").fillna(0).reset_index()
    for c in ("pair_instants", "contact_events", "people_exposed", "people_observed"):
        out[c] = out[c].astype(np.int64)
    out["hour_start_utc"] = pd.Timestamp(EPOCH) + pd.to_timedelta(out["hour"] * 3600, unit="s")
    out["contact_s"] = out["pair_instants"] * result.period_s
    return out[["camera_id", "hour_start_utc", "pair_instants", "contact_events", "people_exposed",
                "people_observed", "person_s", "contact_s"]]
