"""2-metre proximity counts: truth against what the pipeline's positions give.

1. ETH / BIWI (``../shared/data/opentraj_eth``): counts on the annotated world tracks (``obsmat.txt``, metres,
   2.5 Hz) are the truth. There is no video here, so the "pipeline" positions are those tracks seen the way the
   pipeline sees them: projected into the image with the sequence's homography, the foot point perturbed like a
   detector box's bottom centre (Gaussian pixel noise, missed detections), mapped back to the ground through an
   explicit-homography camera, cleaned and counted. This measures how foot-point noise and misses move the counts.
2. Synthetic clips with planted walking pairs: the full pipeline (rendered video -> replayed noisy detections ->
   ByteTrack -> automatic metric camera from the VP -> BEV -> national grid -> cleaning -> proximity) against the
   renderer's exact positions of the same people at the same frames.

    python pipelines/evaluate_proximity.py [--eth ../shared/data/opentraj_eth] [--synthetic 6] [--out DIR]
        [--frame-stride 3] [--min-event S]

``--min-event S``: the shortest contact event counted (default 0.2 s, the pipeline's; 0 counts every one), for
truth and pipeline alike.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

from topview.analytics.camera_day import AnalyticsConfig, analyse_camera
from topview.analytics.positions import from_observations
from topview.analytics.proximity import MIN_EVENT_S
from topview.camera.homography import explicit_homography

HERE = Path(__file__).resolve().parent
ROW_COL = np.array([[0, 1, 0], [1, 0, 0], [0, 0, 1]], float)  # ETH's H takes (row, col, 1)
STEP_S = 0.4


def eth_tracks(folder: Path) -> tuple[pd.DataFrame, np.ndarray, tuple[int, int]]:
    d = np.loadtxt(folder / "obsmat.txt")
    step = np.median(np.diff(np.unique(d[:, 0])))
    pos = pd.DataFrame({"t_s": (d[:, 0] - d[:, 0].min()) / step * STEP_S, "track_id": d[:, 1].astype(int),
                        "class": "person", "x": d[:, 2], "y": d[:, 4]})
    import cv2

    h, w = cv2.imread(str(folder / "reference.png")).shape[:2]
    return pos, np.loadtxt(folder / "H.txt") @ ROW_COL, (w, h)


def seen_by_pipeline(pos: pd.DataFrame, H_xy: np.ndarray, size: tuple[int, int], noise_px: float, miss: float,
                     rng: np.random.Generator) -> pd.DataFrame:
    cam = explicit_homography(size[0], size[1], homography=H_xy)
    px = cam.to_image(pos[["x", "y"]].to_numpy())
    px = px + rng.normal(0, noise_px, px.shape)
    keep = rng.random(len(pos)) >= miss
    ground = cam.to_ground(px[keep])
    return pos[keep].assign(x=ground[:, 0], y=ground[:, 1]).dropna(subset=["x", "y"])


def counts(pos: pd.DataFrame, clean: bool, min_event_s: float = MIN_EVENT_S) -> dict:
    s = analyse_camera(pos, "eval", config=AnalyticsConfig(clean=clean, min_event_s=min_event_s)).summary
    return {k: s[k] for k in ("pair_instants", "contact_events", "people_exposed")}


def rel(a, b):
    return (a - b) / b if b else np.nan


def eth_table(root: Path, seeds: int = 5, min_event_s: float = MIN_EVENT_S) -> pd.DataFrame:
    rows = []
    for seq in ("seq_eth", "seq_hotel"):
        pos, H_xy, size = eth_tracks(root / seq)
        truth = counts(pos, False, min_event_s)
        rows.append({"sequence": seq, "positions": "obsmat (truth)", **truth})
        for noise, miss in ((0, 0), (1, 0), (2, 0), (4, 0), (2, 0.1), (4, 0.2)):
            for clean in (False, True):
                got = [counts(seen_by_pipeline(pos, H_xy, size, noise, miss, np.random.default_rng(s)), clean,
                              min_event_s)
                       for s in range(seeds if noise or miss else 1)]
                mean = {k: float(np.mean([g[k] for g in got])) for k in truth}
                rows.append({"sequence": seq, "positions": f"foot noise {noise} px, miss {miss:.0%}"
                             + (", cleaned" if clean else ""), **mean,
                             **{f"{k}_err": rel(mean[k], truth[k]) for k in truth}})
    return pd.DataFrame(rows)


def synthetic_table(n: int, out: Path, frame_stride: int = 1, min_event_s: float = MIN_EVENT_S,
                    tracker: dict | None = None) -> pd.DataFrame:
    """``tracker``: manifest ``tracker`` settings over the defaults (e.g. ``{"seed_inside_max": {}}``)."""
    from topview.io.manifest import parse_manifest
    from topview.pipeline import run_clip
    from topview.synth import GeoPose, make_scene, render_clip

    rows = []
    for seed in range(41, 41 + n):
        pose = GeoPose(f"90000.{seed:05d}", "synthetic", 51.505 + seed * 1e-4, -0.12, float(seed * 37 % 360))
        clip = render_clip(make_scene(seed, frames=250, n_close_pairs=3), out / f"s{seed}", pose)
        manifest = parse_manifest({"cameras": [{"id": pose.camera_id, "lat": pose.lat, "lon": pose.lon,
                                                "heading_deg": pose.heading_deg}],
                                   "detector": {"frame_stride": frame_stride}, "tracker": tracker or {}})
        result = run_clip(clip.video, manifest, out_root=out / "runs", write_rerun=False,
                          detector="replay:auto?noise=0.03&miss=0.1&fp=0.3&seed=1")
        o = pd.read_parquet(clip.objects)
        truth = pd.DataFrame({"t_s": o["t_s"], "track_id": o["object_id"], "class": o["class"], "x": o["easting"],
                              "y": o["northing"]})
        pipe = from_observations(result.tracks, pose.camera_id, clip.video.name, 0.0,
                                 (pose.lon, pose.lat, pose.heading_deg))
        t, p = counts(truth, False, min_event_s), counts(pipe, True, min_event_s)
        rows.append({"clip": f"seed {seed}", **{f"true_{k}": v for k, v in t.items()},
                     **{f"pipeline_{k}": v for k, v in p.items()}})
    table = pd.DataFrame(rows)
    total = table.drop(columns="clip").sum()
    return pd.concat([table, pd.DataFrame([{"clip": "TOTAL", **total.to_dict()}])], ignore_index=True)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--eth", type=Path, default=HERE.parent.parent / "shared/data/opentraj_eth")
    ap.add_argument("--synthetic", type=int, default=6, help="synthetic clips (0: skip)")
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--frame-stride", type=int, default=1, help="synthetic clips: detect every Nth frame")
    ap.add_argument("--tracker-settings", type=json.loads, default=None, metavar="JSON",
                    help='synthetic clips: the manifest\'s tracker settings, e.g. \'{"seed_inside_max": {}}\'')
    ap.add_argument("--min-event", type=float, default=MIN_EVENT_S, metavar="S",
                    help=f"shortest contact event counted (s; default {MIN_EVENT_S:g}; 0: every one)")
    args = ap.parse_args(argv)
    with pd.option_context("display.width", 220, "display.max_columns", 20, "display.float_format", "{:.3f}".format):
        if args.eth.is_dir():
            print("ETH/BIWI: counts from the annotated world tracks vs the same tracks seen through the pipeline")
            print(eth_table(args.eth, min_event_s=args.min_event).to_string(index=False))
        if args.synthetic:
            with tempfile.TemporaryDirectory() as tmp:
                out = args.out or Path(tmp)
                print("\nSynthetic clips: full pipeline vs the renderer's exact positions")
                print(synthetic_table(args.synthetic, out, args.frame_stride, args.min_event,
                                      args.tracker_settings).to_string(index=False))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
