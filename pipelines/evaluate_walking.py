"""The walking-speed check of ``calibration.json`` (``speed_check.walking_mps``): how fast people walk under a
clip's calibration, where no size along their paths is known, so a scale far off shows as people walking at 0.8 or
2.2 m/s.

(i) the reference: each annotated walker's median speed on ETH and Hotel (``obsmat.txt``, metric truth), the median
over walkers and its quartiles; (ii) the check itself: synthetic clips through the whole pipeline as ``topview run``
runs them (replayed boxes with noise, misses and false positives; the automatic metric camera), our walkers' median
beside the renderer's (``objects.parquet``: each walking person's median speed).

    python pipelines/evaluate_walking.py [--seeds 11 12 13 21 22 23] [--frames 250]
"""

from __future__ import annotations

import argparse
import json
import tempfile
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import pandas as pd

DATA = Path(__file__).resolve().parent.parent.parent / "shared" / "data"
WALKING_MIN_MPS = 0.5  # a walker, not someone standing (the stationary flag's threshold)


def eth_walkers() -> pd.DataFrame:
    """Per ETH / Hotel sequence: walkers, the median of each one's median speed, its quartiles (m/s)."""
    rows = []
    for seq in ("seq_eth", "seq_hotel"):
        path = DATA / "opentraj_eth" / seq / "obsmat.txt"
        if not path.exists():
            continue
        obs = np.loadtxt(path)  # frame, id, x, 0, y, vx, 0, vy
        per_person = pd.Series(np.hypot(obs[:, 5], obs[:, 7])).groupby(obs[:, 1]).median()
        walking = per_person[per_person >= WALKING_MIN_MPS]
        rows.append({"sequence": seq, "walkers": len(walking), "median_mps": walking.median(),
                     "q25_mps": walking.quantile(0.25), "q75_mps": walking.quantile(0.75)})
    return pd.DataFrame(rows)


def synthetic(seeds: list[int], frames: int) -> pd.DataFrame:
    """Per synthetic clip: our walkers and their median under the automatic calibration, the renderer's."""
    from topview.cli import main as cli
    from topview.synth import GeoPose, make_scene, render_clip

    start = datetime(2026, 6, 2, 7, 0, tzinfo=timezone.utc)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        for seed in seeds:
            pose = GeoPose(f"90000.{seed:05d}", f"synthetic {seed}", 51.5, -0.13, 40.0)
            folder = root / "archive" / pose.camera_id
            render_clip(make_scene(seed, frames=frames), folder, pose, start)
            clip = next(folder.glob("*.mp4"))
            cli(["run", str(clip), "--detector", "replay:auto?noise=0.03&miss=0.1&fp=0.3&seed=1",
                 "--out", str(root / "out"), "--no-rerun", "-q"])
            cal = json.loads(next((root / "out" / pose.camera_id).glob("*/calibration.json")).read_text())
            objects = pd.read_parquet(clip.with_suffix(".objects.parquet"))
            people = objects[(objects["class"] == "person") & (objects["speed_mps"] >= WALKING_MIN_MPS)]
            truth = people.groupby("object_id")["speed_mps"].median()
            check = cal["speed_check"]
            rows.append({"seed": seed, "walkers": check["walkers"], "walking_mps": check["walking_mps"],
                         "true_walkers": len(truth), "true_walking_mps": truth.median(),
                         "focal_px": cal["focal_px"], "focal_source": cal["focal_source"],
                         "warned": check["walking_off"]})
    out = pd.DataFrame(rows)
    out["ratio"] = out["walking_mps"] / out["true_walking_mps"]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, nargs="+", default=[11, 12, 13, 21, 22, 23])
    ap.add_argument("--frames", type=int, default=250)
    args = ap.parse_args()
    pd.set_option("display.width", 200)
    pd.set_option("display.float_format", "{:.3f}".format)
    print("\n== How fast annotated people walk (ETH / Hotel, metric truth) ==")
    print(eth_walkers().to_string(index=False))
    print("\n== Synthetic clips through the pipeline: our walkers' median speed against the renderer's ==")
    table = synthetic(args.seeds, args.frames)
    print(table.to_string(index=False))
    print(f"  ratio ours / true: median {table['ratio'].median():.3f}, range {table['ratio'].min():.3f}-"
          f"{table['ratio'].max():.3f}; warned {int(table['warned'].sum())} of {len(table)}")


if __name__ == "__main__":
    main()
