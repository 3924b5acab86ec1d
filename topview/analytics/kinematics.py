"""Per-track time steps, dwell weights and smoothed speeds, all as grouped column operations."""

from __future__ import annotations

import numpy as np
import pandas as pd

STATIONARY_MPS = 0.5
#: a track unseen for longer than this is lost there: the gap adds no dwell time
MAX_GAP_S = 2.0


def sort_tracks(pos: pd.DataFrame) -> pd.DataFrame:
    """By camera (when there is a ``camera_id`` column), track and time: each track's rows contiguous."""
    keys = ["camera_id", "track_id", "t_s"] if "camera_id" in pos else ["track_id", "t_s"]
    return pos.sort_values(keys, kind="stable").reset_index(drop=True)


def pack_codes(*columns) -> np.ndarray:
    """One int per distinct combination of the columns (hash factorize of packed int64 codes: no tuples)."""
    key = np.zeros(len(columns[0]), np.int64)
    for col in columns:
        codes, uniques = pd.factorize(col)
        key = key * (len(uniques) + 1) + codes
    return pd.factorize(key)[0]


def track_key(pos: pd.DataFrame) -> np.ndarray:
    """An int per distinct track; track ids need only be unique within a camera."""
    if "camera_id" in pos:
        return pack_codes(pos["camera_id"], pos["track_id"])
    return pd.factorize(pos["track_id"])[0]


def sample_period_s(pos: pd.DataFrame) -> float:
    """The typical time between two observations of one track (the frame or annotation period)."""
    key, t = track_key(pos), pos["t_s"].to_numpy(float)
    order = np.lexsort((t, key))  # two arrays, not the whole table
    key, t = key[order], t[order]
    dt = np.diff(t)[key[1:] == key[:-1]]
    dt = dt[dt > 0]
    return float(np.median(dt)) if len(dt) else 1.0


def dwell_weights(pos: pd.DataFrame, period_s: float | None = None, max_gap_s: float = MAX_GAP_S) -> np.ndarray:
    """Seconds each observation stands for (midpoint rule): half the step to each neighbour of its track.

    A track's ends get half a sample period each, so a track's weights sum to ``last - first + period``;
    a step longer than ``max_gap_s`` contributes nothing (the road user was not seen then).
    Needs ``pos`` sorted by track and time (:func:`sort_tracks`).
    """
    if pos.empty:  # (a camera that saw no one of the classes asked for)
        return np.zeros(0)
    period = sample_period_s(pos) if period_s is None else period_s
    tid, t = track_key(pos), pos["t_s"].to_numpy(float)
    same_prev = np.r_[False, tid[1:] == tid[:-1]]
    step = np.r_[np.nan, np.diff(t)]
    step = np.where(same_prev, step, np.nan)
    half_prev = np.where(same_prev, np.where(step <= max_gap_s, step / 2, 0.0), period / 2)
    same_next = np.r_[same_prev[1:], False]
    half_next = np.where(same_next, np.r_[half_prev[1:], 0.0], period / 2)
    return half_prev + half_next


def smoothed_speed(pos: pd.DataFrame, window_s: float = 1.0) -> np.ndarray:
    """m/s from a centred difference over about ``window_s`` per track (sorted input), after a median filter.

    Detector positions jitter frame to frame; a per-step speed would call a parked car moving.
    """
    period = sample_period_s(pos)
    k = max(1, int(round(window_s / 2 / period)))
    g = pos[["t_s", "x", "y"]].copy()
    g["track_id"] = track_key(pos)
    grp = g.groupby("track_id")
    # tracks shorter than the window: their raw end-to-end speed
    span = {c: grp[c].transform("last") - grp[c].transform("first") for c in ("x", "y", "t_s")}
    with np.errstate(invalid="ignore", divide="ignore"):
        overall = (np.hypot(span["x"], span["y"]) / span["t_s"]).where(span["t_s"] > 0)
    for col in ("x", "y"):
        g[col] = grp[col].rolling(2 * (k // 2) + 1, center=True, min_periods=1).median().reset_index(level=0, drop=True)
    grp = g.groupby("track_id")
    fwd = {c: grp[c].shift(-k).fillna(g[c]) for c in ("x", "y", "t_s")}
    back = {c: grp[c].shift(k).fillna(g[c]) for c in ("x", "y", "t_s")}
    dt = fwd["t_s"] - back["t_s"]
    dist = np.hypot(fwd["x"] - back["x"], fwd["y"] - back["y"])
    with np.errstate(invalid="ignore", divide="ignore"):
        speed = (dist / dt).where(dt > 0)
    # near a track's ends the window (and the median) is cut short: use the nearest full-window speed
    reach = k + k // 2
    full = (grp["t_s"].shift(-reach).notna() & grp["t_s"].shift(reach).notna())
    speed = speed.where(full).groupby(g["track_id"]).ffill().groupby(g["track_id"]).bfill()
    speed = speed.fillna(overall).fillna(0.0).to_numpy()
    return speed


def with_motion(pos: pd.DataFrame) -> pd.DataFrame:
    """Sorted positions with ``speed_mps`` and ``stationary`` (kept when already present, computed otherwise)."""
    out = sort_tracks(pos)
    if "speed_mps" not in out or out["speed_mps"].isna().all():
        out["speed_mps"] = smoothed_speed(out)
    elif out["speed_mps"].isna().any():
        fill = smoothed_speed(out).copy()
        if "stationary" in out:  # flagged stationary with no speed (its box stood still in the image): a speed
            # from its positions would contradict the flag (the real 12-clip night: 59 such rows at 0.8-4.4 m/s)
            fill[out["stationary"].fillna(False).to_numpy(bool)] = np.nan
        out["speed_mps"] = out["speed_mps"].fillna(pd.Series(fill, index=out.index))
    if "stationary" not in out:
        out["stationary"] = out["speed_mps"].to_numpy() < STATIONARY_MPS
    out["stationary"] = out["stationary"].fillna(False).astype(bool)
    return out
