"""Proximity + occupancy at city scale: ~10 million pedestrian observations (about 900 cameras x 1 hour).

Each camera-hour is twelve 10-second JamCam-like clips at 25 fps; people walk straight lines at 1.0-1.6 m/s with
0.1 m position noise, busier cameras drawn from a log-normal. Prints a table: seconds and peak memory (RSS) per
stage, and the ratio to a naive pairwise pandas baseline (self-merge on camera and instant) on a subset.

    python benchmarks/bench_analytics.py [--observations 10_000_000] [--cameras 900] [--naive-cameras 20]
"""

from __future__ import annotations

import argparse
import resource
import time

import numpy as np
import pandas as pd

from topview.analytics.occupancy import occupancy_grid
from topview.analytics.proximity import proximity

FPS, CLIP_FRAMES, CLIPS = 25.0, 250, 12


def city_positions(n_obs: int, n_cameras: int, seed: int = 0) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    n_tracks = n_obs // CLIP_FRAMES
    busy = rng.lognormal(0, 1.0, n_cameras)
    cam = rng.choice(n_cameras, n_tracks, p=busy / busy.sum())
    clip = rng.integers(0, CLIPS, n_tracks)
    e0 = 525000 + rng.uniform(-8000, 8000, n_cameras)
    n0 = 180000 + rng.uniform(-6000, 6000, n_cameras)
    p0 = np.column_stack([e0[cam], n0[cam]]) + rng.uniform(-15, 15, (n_tracks, 2))
    ang = rng.uniform(0, 2 * np.pi, n_tracks)
    v = rng.uniform(1.0, 1.6, n_tracks)[:, None] * np.column_stack([np.cos(ang), np.sin(ang)])
    f = np.tile(np.arange(CLIP_FRAMES), n_tracks)
    k = np.repeat(np.arange(n_tracks), CLIP_FRAMES)
    t_clip = f / FPS
    xy = p0[k] + v[k] * t_clip[:, None] + rng.normal(0, 0.1, (len(k), 2))
    names = np.array([f"00001.{i:05d}" for i in range(n_cameras)])
    return pd.DataFrame({
        "camera_id": pd.Categorical(names[cam[k]]), "t_s": clip[k] * 300.0 + t_clip,
        "track_id": (k + 1).astype(np.int64), "class": pd.Categorical(np.full(len(k), "person")),
        "x": xy[:, 0], "y": xy[:, 1], "speed_mps": np.hypot(*v.T)[k], "stationary": np.zeros(len(k), bool)})


def naive_pairs(pos: pd.DataFrame, threshold: float) -> int:
    """The obvious pandas answer: merge every person with every other at the same camera and instant."""
    p = pos[["camera_id", "t_s", "track_id", "x", "y"]]
    m = p.merge(p, on=["camera_id", "t_s"], suffixes=("_a", "_b"))
    m = m[m["track_id_a"] < m["track_id_b"]]
    return int((np.hypot(m["x_a"] - m["x_b"], m["y_a"] - m["y_b"]) < threshold).sum())


def against_naive(label: str, pos: pd.DataFrame) -> list[tuple]:
    """Two table rows: our proximity and the naive self-merge on the same positions, timed, counts compared."""
    t0 = time.perf_counter()
    ours = len(proximity(pos, 2.0).pairs)
    t_ours = time.perf_counter() - t0
    t0 = time.perf_counter()
    naive = naive_pairs(pos, 2.0)
    t_naive = time.perf_counter() - t0
    return [(f"{label}: ours", t_ours, peak_gib(), f"{ours:,} pair-instants"),
            (f"{label}: naive pandas self-merge", t_naive, peak_gib(),
             f"{naive:,} pair-instants; naive/ours time {t_naive / t_ours:.1f}x; equal: {naive == ours}")]


def peak_gib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20  # ru_maxrss is KiB on Linux


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--observations", type=int, default=10_000_000)
    ap.add_argument("--cameras", type=int, default=900)
    ap.add_argument("--naive-cameras", type=int, default=20)
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    pos = city_positions(args.observations, args.cameras)
    rows = [("generate", time.perf_counter() - t0, peak_gib(), f"{len(pos):,} observations")]
    t0 = time.perf_counter()
    prox = proximity(pos, 2.0)
    t_prox = time.perf_counter() - t0
    rows.append(("proximity (pairs + events)", t_prox, peak_gib(),
                 f"{len(prox.pairs):,} pair-instants, {len(prox.events):,} events"))
    t0 = time.perf_counter()
    occ = occupancy_grid(pos, 1.0)
    t_occ = time.perf_counter() - t0
    rows.append(("occupancy (1 m cells)", t_occ, peak_gib(), f"{len(occ):,} cell rows"))
    rows.append(("proximity + occupancy", t_prox + t_occ, peak_gib(), "target < 60 s, < 8 GiB"))
    # naive vs ours on the same subset of cameras, then on a crowded scene (a station forecourt: 80 people in
    # view per frame, one camera, 3,000 frames)
    sub = pos[pos["camera_id"].isin(pos["camera_id"].cat.categories[: args.naive_cameras])].copy()
    sub["camera_id"] = sub["camera_id"].cat.remove_unused_categories()
    rows += against_naive(f"subset ({args.naive_cameras} cameras, {len(sub):,} obs)", sub)
    crowd = city_positions(80 * CLIP_FRAMES * CLIPS, 1, seed=1)
    rows += against_naive(f"crowded camera ({len(crowd):,} obs, ~80 in view)", crowd)
    print(f"{'stage':<66} {'seconds':>8} {'peak GiB':>9}  notes")
    for name, s, mem, note in rows:
        print(f"{name:<66} {s:8.1f} {mem:9.2f}  {note}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
