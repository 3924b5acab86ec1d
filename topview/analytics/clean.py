"""Repair tracks in ground coordinates before counting anything (the paper's trajectory cleaning).

1. Drop single-observation spikes and split tracks at implausible jumps (faster than the class can move: a
   detector glitch or an identity swap) and at sudden reversals of a fast-moving track (two road users crossing
   and swapping ids).
2. Stitch fragments of one road user: a track that ends and another of the same class that starts shortly after,
   where the first one's velocity predicts the second one's start. One assignment (Hungarian) over all gated
   end/start pairs, so each fragment joins at most one before and one after.
3. Drop very short tracks (a few observations, under half a second): spurious detections.

Input: a positions table with ``t_s, track_id, class, x, y`` (metres, any projected frame). Every other column is
carried along; the original id is kept as ``source_track_id``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import pandas as pd
from scipy.optimize import linear_sum_assignment
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from topview.analytics.kinematics import sample_period_s, sort_tracks, track_key

#: fastest plausible ground speed per class (m/s): a sprinting person, a fast cyclist, 75 mph for motor vehicles
MAX_SPEED_MPS = {"person": 7.0, "bicycle": 15.0, "motorcycle": 35.0, "car": 35.0, "bus": 25.0, "truck": 30.0}


@dataclass(frozen=True)
class CleaningConfig:
    jump_slack_m: float = 3.0  # position noise allowed on top of max speed x time step
    jump_slack_per_m: float = 0.05  # more slack far away, when a ``range_m`` column says how far
    reversal_min_mps: float = 2.5  # a swap reversal needs both sides faster than this
    reversal_deg: float = 120.0
    stitch_max_gap_s: float = 4.0
    stitch_radius_m: float = 2.5  # prediction error allowed at a zero gap ...
    stitch_radius_per_s: float = 1.0  # ... growing with the gap
    stitch_speed_tol_mps: float = 3.0
    velocity_window_s: float = 1.0
    min_duration_s: float = 0.5
    min_observations: int = 3


@dataclass
class CleaningReport:
    input_tracks: int = 0
    input_observations: int = 0
    spikes_dropped: int = 0
    jump_splits: int = 0
    reversal_splits: int = 0
    stitches: int = 0
    short_tracks_dropped: int = 0
    short_observations_dropped: int = 0
    output_tracks: int = 0
    output_observations: int = 0

    def as_dict(self) -> dict:
        return asdict(self)


def _steps(x, y, t, tid):
    same = np.r_[False, tid[1:] == tid[:-1]]
    d = np.r_[0.0, np.hypot(np.diff(x), np.diff(y))]
    dt = np.r_[0.0, np.diff(t)]
    return same, d, dt


def _allowed(vmax, dt, slack):
    return vmax * dt + slack


def _segment_velocity(x, y, t, first, last, k, at_end: bool):
    """Velocity over the last (or first) ``k`` steps of each segment given its first/last row indices."""
    if at_end:
        a, b = np.maximum(first, last - k), last
    else:
        a, b = first, np.minimum(last, first + k)
    dt = t[b] - t[a]
    with np.errstate(invalid="ignore", divide="ignore"):
        vx = np.where(dt > 0, (x[b] - x[a]) / dt, 0.0)
        vy = np.where(dt > 0, (y[b] - y[a]) / dt, 0.0)
    return vx, vy


def clean_trajectories(pos: pd.DataFrame, config: CleaningConfig | None = None
                       ) -> tuple[pd.DataFrame, CleaningReport]:
    """Cleaned positions (new consecutive ``track_id``, original in ``source_track_id``) and what was done."""
    cfg = config or CleaningConfig()
    report = CleaningReport(input_tracks=int(pos["track_id"].nunique()), input_observations=len(pos))
    if pos.empty:
        out = pos.copy()
        out["source_track_id"] = out["track_id"]
        return out, report
    df = sort_tracks(pos)
    if "source_track_id" not in df:
        df["source_track_id"] = df["track_id"]
    vmax = df["class"].map(MAX_SPEED_MPS).fillna(35.0).to_numpy()
    rng = df["range_m"].to_numpy(float) if "range_m" in df else np.zeros(len(df))
    slack = cfg.jump_slack_m + cfg.jump_slack_per_m * np.nan_to_num(rng)

    # 1a. spikes: one observation far off while its neighbours agree with each other
    x, y, t = (df[c].to_numpy(float) for c in ("x", "y", "t_s"))
    tid = track_key(df)
    same, d, dt = _steps(x, y, t, tid)
    jump = same & (d > _allowed(vmax, dt, slack))
    nxt_same = np.r_[same[1:], False]
    skip_d = np.hypot(np.r_[x[2:] - x[:-2], 0, 0], np.r_[y[2:] - y[:-2], 0, 0])
    skip_d = np.r_[0.0, skip_d[:-1]]  # distance from i-1 to i+1, stored at i
    skip_dt = np.r_[0.0, np.r_[t[2:] - t[:-2], 0, 0][:-1]]
    spike = jump & nxt_same & (skip_d <= _allowed(vmax, skip_dt, slack))
    df, slack, vmax = df[~spike].reset_index(drop=True), slack[~spike], vmax[~spike]
    report.spikes_dropped = int(spike.sum())

    # 1b. split at the remaining jumps and at fast reversals
    x, y, t = (df[c].to_numpy(float) for c in ("x", "y", "t_s"))
    tid = track_key(df)
    same, d, dt = _steps(x, y, t, tid)
    jump = same & (d > _allowed(vmax, dt, slack))
    period = sample_period_s(df)
    k = max(1, int(round(cfg.velocity_window_s / period)))
    grp = df.assign(_tk=tid).groupby("_tk")
    back = {c: grp[c].shift(k) for c in ("x", "y", "t_s")}
    fwd = {c: grp[c].shift(-k) for c in ("x", "y", "t_s")}
    with np.errstate(invalid="ignore", divide="ignore"):
        vb = np.column_stack([(x - back["x"]) / (t - back["t_s"]), (y - back["y"]) / (t - back["t_s"])])
        vf = np.column_stack([(fwd["x"] - x) / (fwd["t_s"] - t), (fwd["y"] - y) / (fwd["t_s"] - t)])
        sb, sf = np.hypot(*vb.T), np.hypot(*vf.T)
        cos = (vb * vf).sum(1) / (sb * sf)
    reverse = (sb > cfg.reversal_min_mps) & (sf > cfg.reversal_min_mps) & (cos < np.cos(np.radians(cfg.reversal_deg)))
    reverse = np.nan_to_num(reverse).astype(bool) & same
    # a swap at row s flags rows s-k .. s+k-1 (the windows straddling it): split once, in the run's middle
    run_first = np.flatnonzero(reverse & ~np.r_[False, reverse[:-1]])
    run_last = np.flatnonzero(reverse & ~np.r_[reverse[1:], False])
    reverse_start = np.zeros(len(df), bool)
    reverse_start[(run_first + run_last + 1) // 2] = True
    reverse_start &= same
    split = jump | reverse_start
    report.jump_splits, report.reversal_splits = int(jump.sum()), int((reverse_start & ~jump).sum())
    seg = np.cumsum(~same | split) - 1  # 0-based segment per row, contiguous

    # 2. stitch segments: ends x starts, gated, one assignment
    n_seg = int(seg[-1]) + 1
    starts = np.r_[0, np.flatnonzero(np.diff(seg)) + 1]
    ends = np.r_[starts[1:] - 1, len(df) - 1]
    cls = df["class"].to_numpy()[starts]
    cam = (pd.factorize(df["camera_id"])[0] if "camera_id" in df else np.zeros(len(df), int))[starts]
    kv = max(1, int(round(cfg.velocity_window_s / period)))
    vex, vey = _segment_velocity(x, y, t, starts, ends, kv, at_end=True)
    vsx, vsy = _segment_velocity(x, y, t, starts, ends, kv, at_end=False)
    t0, t1 = t[starts], t[ends]
    order = np.argsort(t0, kind="stable")
    lo = np.searchsorted(t0[order], t1, side="right")
    hi = np.searchsorted(t0[order], t1 + cfg.stitch_max_gap_s, side="right")
    counts = hi - lo
    a = np.repeat(np.arange(n_seg), counts)
    b = order[np.concatenate([np.arange(l, h) for l, h in zip(lo, hi)])] if counts.sum() else np.zeros(0, int)
    gap = t0[b] - t1[a]
    px, py = x[ends[a]] + vex[a] * gap, y[ends[a]] + vey[a] * gap
    err = np.hypot(px - x[starts[b]], py - y[starts[b]])
    radius = cfg.stitch_radius_m + cfg.stitch_radius_per_s * gap
    dv = np.hypot(vex[a] - vsx[b], vey[a] - vsy[b])
    ok = (cls[a] == cls[b]) & (cam[a] == cam[b]) & (gap > 0) & (err < radius) & (dv < cfg.stitch_speed_tol_mps + 0.3 * np.hypot(vex[a], vey[a]))
    a, b, cost = a[ok], b[ok], (err / radius)[ok]
    label = np.arange(n_seg)
    if len(a):
        ua, ia = np.unique(a, return_inverse=True)
        ub, ib = np.unique(b, return_inverse=True)
        big = 1e6
        dense = np.full((len(ua), len(ub)), big)
        np.minimum.at(dense, (ia, ib), cost)
        r, c = linear_sum_assignment(dense)
        keep = dense[r, c] < big
        ea, eb = ua[r[keep]], ub[c[keep]]
        report.stitches = len(ea)
        graph = coo_matrix((np.ones(len(ea)), (ea, eb)), shape=(n_seg, n_seg))
        _, label = connected_components(graph, directed=False)
    track = label[seg]

    # 3. short tracks
    df["track_id"] = track
    g = df.groupby("track_id")["t_s"]
    dur, n = g.transform("max") - g.transform("min"), g.transform("size")
    short = ((dur < cfg.min_duration_s) | (n < cfg.min_observations)).to_numpy()
    report.short_tracks_dropped = int(df.loc[short, "track_id"].nunique())
    report.short_observations_dropped = int(short.sum())
    df = df[~short]
    df["track_id"] = pd.factorize(df["track_id"], sort=False)[0] + 1
    df = sort_tracks(df)
    report.output_tracks = int(df["track_id"].nunique())
    report.output_observations = len(df)
    return df, report
