"""Repair tracks in ground coordinates before counting anything (the paper's trajectory cleaning).

1. Drop single-observation spikes and split tracks at implausible jumps (faster than the class can move: a
   detector glitch or an identity swap) and at sudden reversals of a fast-moving track (two road users crossing
   and swapping ids), where another track reverses at the same time and place: a swap turns two tracks around.
2. Stitch fragments of one road user: a track that ends and another of the same class that starts shortly after,
   where the first one's velocity predicts the second one's start. The last and first ``stitch_trim_s`` of the
   two are left out of that prediction: a road user passing behind another is lost while its box shrinks from
   below, and its foot point runs away over those frames (synthetic crowds: people walking at 1.2 m/s ended their
   tracks at 4-20 m/s, 1-3 m off their path). One assignment (Hungarian) over all gated end/start pairs, so each
   fragment joins at most one before and one after.
3. Drop very short tracks (a few observations, under half a second): spurious detections.

Input: a positions table with ``t_s, track_id, class, x, y`` (metres, any projected frame). Every other column is
carried along; the original id is kept as ``source_track_id``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np
import pandas as pd
from scipy.optimize import linear_sum_assignment
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from topview.analytics.kinematics import sample_period_s, sort_tracks, track_key

#: fastest plausible ground speed per class (m/s): a sprinting person, a fast cyclist, 75 mph for motor vehicles
MAX_SPEED_MPS = {"person": 7.0, "bicycle": 15.0, "motorcycle": 35.0, "car": 35.0, "bus": 25.0, "truck": 30.0}


#: stitching gates per class: people walk in groups and enter where others leave, so theirs are tight
STITCH_GATES = {"person": (0.8, 0.4, 0.5), "bicycle": (1.5, 0.8, 1.5), "motorcycle": (2.5, 1.0, 3.0),
                "car": (2.5, 1.0, 3.0), "bus": (2.5, 1.0, 3.0), "truck": (2.5, 1.0, 3.0)}


@dataclass(frozen=True)
class CleaningConfig:
    jump_slack_m: float = 3.0  # position noise allowed on top of max speed x time step
    jump_slack_per_m: float = 0.05  # more slack far away, when a ``range_m`` column says how far
    split_max_range_m: float = 60.0  # beyond this (with ``range_m``) positions are too noisy to judge a jump
    reversal_min_mps: float = 2.5  # a swap reversal needs both sides faster than this
    reversal_deg: float = 120.0
    #: a reversal splits a track only with another track reversing this near (m) and this soon (s): alone it is a
    #: box's bottom bobbing as a queued vehicle is hidden and shown by the one in front (JamCam 07355: 8 false
    #: splits, IDF1 0.656 -> 0.609), not two road users swapping ids
    swap_partner_m: float = 5.0
    swap_partner_s: float = 0.5
    stitch_max_gap_s: float = 4.0
    stitch_trim_s: float = 0.4  # a fragment's end and start this long are left out of the stitch's prediction
    #: class -> (prediction error allowed at a zero gap m, its growth m/s, velocity mismatch allowed m/s)
    stitch_gates: dict = field(default_factory=lambda: dict(STITCH_GATES))
    velocity_window_s: float = 1.0
    min_duration_s: float = 0.5
    min_observations: int = 3
    fill_max_gap_s: float = 2.0  # interpolate missed instants in gaps up to this long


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
    filled_observations: int = 0
    output_tracks: int = 0
    output_observations: int = 0

    def as_dict(self) -> dict:
        return asdict(self)


def _median_path(df: pd.DataFrame, tid: np.ndarray, window: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """Per-track centred moving median of the positions: removes jitter and single outliers, keeps real steps."""
    g = pd.DataFrame({"k": tid, "x": df["x"].to_numpy(float), "y": df["y"].to_numpy(float)}).groupby("k")
    return tuple(g[c].rolling(window, center=True, min_periods=1).median().to_numpy() for c in ("x", "y"))


def _run_middles(flag: np.ndarray) -> np.ndarray:
    """Row index of the middle of each run of consecutive True values."""
    first = np.flatnonzero(flag & ~np.r_[False, flag[:-1]])
    last = np.flatnonzero(flag & ~np.r_[flag[1:], False])
    return (first + last + 1) // 2


def _steps(x, y, t, tid):
    same = np.r_[False, tid[1:] == tid[:-1]]
    d = np.r_[0.0, np.hypot(np.diff(x), np.diff(y))]
    dt = np.r_[0.0, np.diff(t)]
    return same, d, dt


def _allowed(vmax, dt, slack):
    return vmax * dt + slack


def _with_partner(flag, tid, cam, x, y, t, within_m: float, within_s: float) -> np.ndarray:
    """Mask of the flagged rows with a flagged row of another track of the same camera within ``within_m`` (in x
    and in y) and ``within_s``: one KD-tree over (x, y, scaled time, camera) with the max-norm."""
    out = np.zeros(len(flag), bool)
    rows = np.flatnonzero(flag)
    if len(rows) < 2:
        return out
    pts = np.column_stack([x[rows], y[rows], t[rows] * (within_m / within_s), cam[rows] * 10 * within_m])
    pairs = cKDTree(pts).query_pairs(within_m, p=np.inf, output_type="ndarray")
    pairs = pairs[tid[rows[pairs[:, 0]]] != tid[rows[pairs[:, 1]]]]
    out[rows[pairs.ravel()]] = True
    return out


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


def _trimmed_ends(t, seg, starts, ends, trim_s: float, window_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Per segment the row ``trim_s`` before its end and the row ``trim_s`` after its start (rows sorted by segment
    and time); a segment too short to keep a ``window_s`` velocity window beside the trim keeps its own ends."""
    rows = np.arange(len(t))
    long_enough = (t[ends] - t[starts]) >= trim_s + window_s
    before_end = t <= (t[ends] - trim_s)[seg] + 1e-9
    after_start = t >= (t[starts] + trim_s)[seg] - 1e-9
    end_at = np.maximum.reduceat(np.where(before_end, rows, -1), starts)
    start_at = np.minimum.reduceat(np.where(after_start, rows, len(t)), starts)
    return np.where(long_enough, end_at, ends), np.where(long_enough, start_at, starts)


INTERPOLATED = ("x", "y", "t_s", "x_m", "y_m", "range_m", "clip_t_s", "frame")


def fill_gaps(df: pd.DataFrame, period_s: float, max_gap_s: float) -> tuple[pd.DataFrame, int]:
    """Insert the instants a track skipped (gaps up to ``max_gap_s``), positions and times interpolated linearly;
    other columns copied from the observation before the gap. New rows have ``filled = True``."""
    key = track_key(df)
    t = df["t_s"].to_numpy(float)
    same_next = np.r_[key[1:] == key[:-1], False]
    dt = np.r_[np.diff(t), 0.0]
    missing = np.where(same_next & (dt <= max_gap_s + 1e-9), np.rint(dt / period_s).astype(np.int64) - 1, 0)
    missing = np.clip(missing, 0, None)
    out = df.assign(filled=df["filled"].to_numpy() if "filled" in df else False)
    if not missing.any():
        return out, 0
    src = np.repeat(np.arange(len(df)), missing)
    j = np.concatenate([np.arange(1, m + 1) for m in missing[missing > 0]])
    frac = j / (missing[src] + 1)
    new = out.iloc[src].copy()
    for col in INTERPOLATED:
        if col in df:
            a, b = df[col].to_numpy(float)[src], df[col].to_numpy(float)[src + 1]
            value = a + (b - a) * frac
            new[col] = np.rint(value).astype(df[col].dtype) if col == "frame" else value
    new["filled"] = True
    filled = pd.concat([out, new], ignore_index=True)
    return sort_tracks(filled), len(new)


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

    # 1a. spikes: one observation far from the median of its neighbours (a moving median keeps straight motion)
    x, y, t = (df[c].to_numpy(float) for c in ("x", "y", "t_s"))
    tid = track_key(df)
    period = sample_period_s(df)
    mx, my = _median_path(df, tid)
    spike = np.hypot(x - mx, y - my) > slack + 2 * vmax * period
    df, slack, vmax = df[~spike].reset_index(drop=True), slack[~spike], vmax[~spike]
    report.spikes_dropped = int(spike.sum())

    # 1b. split at jumps of the median path (it keeps steps, drops jitter) and at fast reversals
    x, y, t = (df[c].to_numpy(float) for c in ("x", "y", "t_s"))
    tid = track_key(df)
    sx, sy = _median_path(df, tid)
    rng_now = df["range_m"].to_numpy(float) if "range_m" in df else np.zeros(len(df))
    same, d, dt = _steps(sx, sy, t, tid)
    near = ~(rng_now > cfg.split_max_range_m)
    jump_rows = same & (d > _allowed(vmax, dt, slack)) & near
    jump = np.zeros(len(df), bool)
    jump[_run_middles(jump_rows)] = True  # an edge of the median path can take a row or two
    k = max(1, int(round(cfg.velocity_window_s / period)))
    grp = pd.DataFrame({"_tk": tid, "x": sx, "y": sy, "t_s": t}).groupby("_tk")
    back = {c: grp[c].shift(k).to_numpy() for c in ("x", "y", "t_s")}
    fwd = {c: grp[c].shift(-k).to_numpy() for c in ("x", "y", "t_s")}
    with np.errstate(invalid="ignore", divide="ignore"):
        vb = np.column_stack([(sx - back["x"]) / (t - back["t_s"]), (sy - back["y"]) / (t - back["t_s"])])
        vf = np.column_stack([(fwd["x"] - sx) / (fwd["t_s"] - t), (fwd["y"] - sy) / (fwd["t_s"] - t)])
        sb, sf = np.hypot(*vb.T), np.hypot(*vf.T)
        cos = (vb * vf).sum(1) / (sb * sf)
    reverse = (sb > cfg.reversal_min_mps) & (sf > cfg.reversal_min_mps) & (cos < np.cos(np.radians(cfg.reversal_deg)))
    reverse = np.nan_to_num(reverse).astype(bool) & same & near
    cam_code = pd.factorize(df["camera_id"])[0] if "camera_id" in df else np.zeros(len(df), int)
    reverse &= _with_partner(reverse, tid, cam_code, sx, sy, t, cfg.swap_partner_m, cfg.swap_partner_s)
    # a swap at row s flags rows s-k .. s+k-1 (the windows straddling it): split once, in the run's middle
    reverse_start = np.zeros(len(df), bool)
    reverse_start[_run_middles(reverse)] = True
    reverse_start &= same & ~jump
    split = (jump & same) | reverse_start
    report.jump_splits, report.reversal_splits = int((jump & same).sum()), int(reverse_start.sum())
    seg = np.cumsum(~same | split) - 1  # 0-based segment per row, contiguous

    # 2. stitch segments: ends x starts, gated, one assignment
    n_seg = int(seg[-1]) + 1
    starts = np.r_[0, np.flatnonzero(np.diff(seg)) + 1]
    ends = np.r_[starts[1:] - 1, len(df) - 1]
    cls = df["class"].to_numpy()[starts]
    seg_range = (df["range_m"].to_numpy(float) if "range_m" in df else np.zeros(len(df)))[ends]
    cam = cam_code[starts]
    kv = max(1, int(round(cfg.velocity_window_s / period)))
    end_at, start_at = _trimmed_ends(t, seg, starts, ends, cfg.stitch_trim_s, cfg.velocity_window_s)
    vex, vey = _segment_velocity(sx, sy, t, starts, end_at, kv, at_end=True)
    vsx, vsy = _segment_velocity(sx, sy, t, start_at, ends, kv, at_end=False)
    t0, t1 = t[starts], t[ends]
    order = np.argsort(t0, kind="stable")
    lo = np.searchsorted(t0[order], t1, side="right")
    hi = np.searchsorted(t0[order], t1 + cfg.stitch_max_gap_s, side="right")
    counts = hi - lo
    a = np.repeat(np.arange(n_seg), counts)
    b = order[np.concatenate([np.arange(l, h) for l, h in zip(lo, hi)])] if counts.sum() else np.zeros(0, int)
    gap = t0[b] - t1[a]
    horizon = t[start_at[b]] - t[end_at[a]]  # from a's trimmed end to b's trimmed start
    px, py = sx[end_at[a]] + vex[a] * horizon, sy[end_at[a]] + vey[a] * horizon
    err = np.hypot(px - sx[start_at[b]], py - sy[start_at[b]])
    gates = np.array([cfg.stitch_gates.get(c, STITCH_GATES["car"]) for c in cls]).reshape(-1, 3)[a]
    radius = gates[:, 0] + gates[:, 1] * horizon + cfg.jump_slack_per_m * np.nan_to_num(seg_range[a])
    dv = np.hypot(vex[a] - vsx[b], vey[a] - vsy[b])
    ok = (cls[a] == cls[b]) & (cam[a] == cam[b]) & (gap > 0) & (err < radius) & \
        (dv < gates[:, 2] + 0.3 * np.hypot(vex[a], vey[a]))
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

    # 4. fill short gaps (missed detections, the gap of a stitch) by linear interpolation
    if cfg.fill_max_gap_s > 0 and len(df):
        df, report.filled_observations = fill_gaps(df, period, cfg.fill_max_gap_s)
    report.output_tracks = int(df["track_id"].nunique())
    report.output_observations = len(df)
    return df, report
