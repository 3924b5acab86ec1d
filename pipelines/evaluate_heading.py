"""How well a road bearing in the manifest heads a camera with no ``heading_deg``, which is what puts its road users on
the map (``calibration.road_bearing_deg``; topview.geo.heading).

1. Synthetic clips (truth: the view's heading) with two-way traffic, through ``topview nightly`` with the replay
   detector: the heading from ``road_bearing_of: view`` (the default: the way the camera looks along the road) and
   from ``traffic`` (the traffic's bearing, for one-way roads), against the rule before 2026-12-24 (the road bearing
   was the dominant traffic's, the clip's way decided by its moving road users, whichever way most went).
2. The real night (the 12 JamCam clips of ``benchmarks/bench_nightly.py``; no true headings): how many clips carry
   traffic both ways, and how far apart the headings of one camera's clips land under each rule, given one road
   bearing for the camera.

    python pipelines/evaluate_heading.py [--seeds 12] [--frames 150] [--no-real]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "benchmarks"))
DAY = "2026-06-02"
START = datetime(2026, 6, 2, 7, 0, tzinfo=timezone.utc)


def old_rule_heading(road_bearing_deg: float, road_yaw_deg: float, tracks: pd.DataFrame) -> float:
    """The rule before 2026-12-24, kept here to measure against: the bearing is the dominant traffic's, and the clip's
    way is whichever way most of its moving road users' tracks went (all classes, any distance)."""
    moving = tracks[~tracks["stationary"]]
    ends = moving.groupby("track_id")["y_m"]
    dy = ends.last() - ends.first()
    away = moving.empty or (dy > 0).sum() >= (dy < 0).sum()
    return float(((road_bearing_deg if away else road_bearing_deg + 180.0) - road_yaw_deg) % 360)


def run_night(manifest: dict, root: Path, out: Path, day: str) -> list[dict]:
    """One ``topview nightly`` run; per clip its camera, calibration.json and tracks."""
    from topview.cli import main

    path = root / f"manifest_{out.name}.yaml"
    path.write_text(yaml.safe_dump(manifest))
    main(["nightly", "--manifest", str(path), "--date", day, "--out", str(out), "--no-rerun", "--no-frames", "-q"])
    rows = []
    for cal_path in sorted(out.glob("runs/*/*/calibration.json")):
        rows.append({"camera": cal_path.parent.parent.name, "clip": cal_path.parent.name,
                     "calibration": json.loads(cal_path.read_text()),
                     "tracks": pd.read_parquet(cal_path.parent / "tracks.parquet")})
    return rows


def synthetic(seeds: int, frames: int, tmp: Path) -> pd.DataFrame:
    from topview.geo.heading import angle_between_deg, traffic_directions
    from topview.synth import make_scene, render_clip
    from topview.synth.clip import GeoPose

    rng = np.random.default_rng(0)
    poses, bearings = [], {}
    for seed in range(seeds):
        pose = GeoPose(f"90000.{10200 + seed:05d}", f"Synthetic {seed}", 51.48 + 0.003 * seed, -0.15 + 0.004 * seed,
                       float(rng.uniform(0, 360)))
        clip = render_clip(make_scene(100 + seed, frames=frames), tmp / "archive" / DAY / pose.camera_id, pose, START)
        truth = json.loads(Path(clip.truth_json).read_text())
        poses.append(pose)
        bearings[pose.camera_id] = truth["geo"]["road_bearing_deg"]  # the road's +Y: away from the camera
    rows = {}
    for of in ("view", "traffic"):
        cameras = [{"id": p.camera_id, "name": p.name, "lat": p.lat, "lon": p.lon,
                    "calibration": {"road_bearing_deg": round(bearings[p.camera_id], 3), "road_bearing_of": of}}
                   for p in poses]
        manifest = {"cameras": cameras, "clips": {"archive_root": str(tmp / "archive"), "glob": "**/*.mp4"},
                    "detector": {"model": "replay:auto?noise=0.03&miss=0.1&fp=0.3&seed=1"}}
        for r in run_night(manifest, tmp, tmp / f"out_{of}", DAY):
            rows.setdefault(r["camera"], {"tracks": r["tracks"], "yaw": r["calibration"]["road_yaw_deg"]})[of] = \
                r["calibration"]["heading_deg"]
    out = []
    for pose in poses:
        r = rows[pose.camera_id]
        away, toward = traffic_directions(r["tracks"])
        old = old_rule_heading(bearings[pose.camera_id], r["yaw"], r["tracks"])

        def err(h):
            return float(angle_between_deg(h, pose.heading_deg)) if h is not None else np.nan
        out.append({"camera": pose.camera_id, "away": away, "toward": toward, "true_heading": pose.heading_deg,
                    "view": err(r.get("view")), "traffic": err(r.get("traffic")), "before": err(old)})
    return pd.DataFrame(out)


def real(tmp: Path, bearing: float = 0.0) -> pd.DataFrame:
    import bench_nightly
    from topview.geo.heading import traffic_directions

    manifest_path = bench_nightly.build_archive(HERE.parent.parent / "shared/data", tmp / "real")
    manifest = yaml.safe_load(manifest_path.read_text())
    for cam in manifest["cameras"]:
        cam.setdefault("calibration", {})["road_bearing_deg"] = bearing
    ids = {p.parent.name for p in (tmp / "real" / "archive").glob("*/*/*.mp4")}
    known = {c["id"] for c in manifest["cameras"]}
    manifest["cameras"] += [{"id": i, "calibration": {"road_bearing_deg": bearing}} for i in sorted(ids - known)]
    out = []
    for r in run_night(manifest, tmp, tmp / "out_real", str(bench_nightly.DAY)):
        cal, t = r["calibration"], r["tracks"]
        away, toward = traffic_directions(t)
        out.append({"camera": r["camera"], "clip": r["clip"][:19], "away": away, "toward": toward,
                    "road_yaw": cal["road_yaw_deg"], "view": cal["heading_deg"],
                    "before": old_rule_heading(bearing, cal["road_yaw_deg"], t) if cal["road_yaw_deg"] is not None
                    else np.nan})
    return pd.DataFrame(out)


def spread_deg(h: pd.Series) -> float:
    """The largest angle between two of a camera's clip headings."""
    from topview.geo.heading import angle_between_deg

    h = h.dropna().to_numpy()
    return float(angle_between_deg(h[:, None], h[None, :]).max()) if len(h) > 1 else np.nan


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=12)
    ap.add_argument("--frames", type=int, default=150)
    ap.add_argument("--no-real", action="store_true", help="leave out the real night (needs ../shared/data)")
    args = ap.parse_args(argv)
    pd.set_option("display.width", 200)
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        syn = synthetic(args.seeds, args.frames, tmp)
        print(f"\nSynthetic clips ({args.seeds}, {args.frames} frames, replay detector): heading error against the "
              "truth (deg; NaN: left off the map)")
        print(syn.round(1).to_string(index=False))
        two_way = ((syn[["away", "toward"]].min(axis=1) > 0)).sum()
        print(f"\n{two_way} of {len(syn)} clips carry vehicles both ways")
        for rule in ("view", "traffic", "before"):
            e = syn[rule]
            print(f"  {rule:8s}: placed {e.notna().sum():2d} / {len(e)}, median error {e.median():6.1f} deg, "
                  f"over 90 deg (facing the wrong way) {int((e > 90).sum())}")
        if not args.no_real:
            rl = real(tmp)
            print("\nReal night (12 JamCam clips; one road bearing, 0 deg, given for every camera): moving vehicles "
                  "each way and the heading per clip")
            print(rl.round(1).to_string(index=False))
            both = (rl[["away", "toward"]].min(axis=1) >= 2).sum()
            print(f"\n{both} of {len(rl)} clips carry 2 or more moving vehicles each way")
            multi = rl.groupby("camera").filter(lambda g: len(g) > 1)
            for cam, g in multi.groupby("camera"):
                print(f"  camera {cam}, {len(g)} clips: headings {spread_deg(g['view']):.1f} deg apart with the "
                      f"road bearing along the view, {spread_deg(g['before']):.1f} deg under the rule before")
    return 0


if __name__ == "__main__":
    sys.exit(main())
