"""``make demo``: three synthetic cameras at real London places, rendered, then run through the pipeline.

Needs no download and no ../shared: detections are the renderer's own boxes replayed with noise, misses and
false positives, since a COCO model cannot be expected to recognise rendered shapes.
"""

from __future__ import annotations

import argparse
import time
from datetime import datetime, timezone
from pathlib import Path

import yaml

from topview.synth import GeoPose, make_scene, render_clip

#: (seed, weather, pose): places in central London, headings chosen along their streets.
DEMO_CAMERAS = (
    (11, "day", GeoPose("90000.00011", "Synthetic: Charing Cross Rd", 51.51223, -0.12940, 350.0)),
    (12, "night", GeoPose("90000.00012", "Synthetic: Strand", 51.51070, -0.12130, 65.0)),
    (13, "rain", GeoPose("90000.00013", "Synthetic: Borough High St", 51.50290, -0.09080, 15.0)),
)
DEMO_START = datetime(2026, 6, 1, 8, 30, tzinfo=timezone.utc)
DEMO_DETECTOR = "replay:auto?noise=0.03&miss=0.1&fp=0.3&seed=1"


def build_demo(out: Path, frames: int = 250) -> Path:
    """Render the demo cameras into ``out/archive/<date>/<camera>/`` and write ``out/data_manifest.yaml``."""
    start = DEMO_START
    for seed, weather, pose in DEMO_CAMERAS:
        folder = out / "archive" / f"{start:%Y-%m-%d}" / pose.camera_id
        render_clip(make_scene(seed, frames=frames, weather=weather), folder, pose, start)
    manifest = {
        "cameras": [{"id": p.camera_id, "name": p.name, "lat": p.lat, "lon": p.lon, "heading_deg": p.heading_deg}
                    for _, _, p in DEMO_CAMERAS],
        "clips": {"archive_root": "archive", "glob": "**/*.mp4", "naming": "{date}/{camera_id}/*.mp4"},
        "detector": {"model": DEMO_DETECTOR},
        "outputs": {"root": "out"},
    }
    path = out / "data_manifest.yaml"
    path.write_text("# written by `make demo` (topview.demo): synthetic cameras at real London coordinates\n"
                    + yaml.safe_dump(manifest, sort_keys=False))
    return path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", type=Path, default=Path("demo_out"))
    ap.add_argument("--frames", type=int, default=250)
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    manifest_path = build_demo(args.out, args.frames)
    print(f"rendered {len(DEMO_CAMERAS)} synthetic cameras in {time.perf_counter() - t0:.0f} s -> {args.out}/archive")
    from topview.cli import main as cli

    day = f"{DEMO_START:%Y-%m-%d}"
    # the nightly runner on the demo archive: every clip through the pipeline (2 worker processes), then the GIS
    code = cli(["nightly", "--manifest", str(manifest_path), "--date", day, "--out", str(args.out)])
    out_root = args.out / "runs"
    print(f"\ndone in {time.perf_counter() - t0:.0f} s. Open a recording in the Rerun viewer:")
    first = sorted(out_root.glob("*/*/recording.rrd"))[0]
    print(f"  .venv/bin/rerun {first}")
    print(f"Ledger: {args.out}/ledger/{day}.jsonl; summary: {args.out}/nightly_{day}.json")
    print(f"GIS: {args.out}/report/{day}/report.html (map, top cameras), london.gpkg and one .gpkg per camera")
    print(f"Tracks: {out_root}/<camera>/<clip>/tracks.parquet (and tracks.mot.txt); ground truth beside each clip "
          f"in {args.out}/archive (*.truth.json, *.objects.parquet)")
    return code


if __name__ == "__main__":
    raise SystemExit(main())
