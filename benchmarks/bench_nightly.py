"""Clips per minute of ``topview nightly`` on this machine, local process pool vs Ray, with the per-clip cost by stage.

Builds a one-day archive from the real JamCam clips in ``../shared/data`` (copies named like TfL archive files),
then runs the full nightly (YOLOX-Nano, ByteTrack, geometry, recordings, GIS, report) once per engine into fresh
folders, in one process so the engines are compared on the same machine state.

    python benchmarks/bench_nightly.py [--data ../shared/data] [--workers 2] [--engines local ray] [--max-frames N]
        [--frame-strides 1 3]
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from datetime import date
from pathlib import Path

import numpy as np
import yaml

HERE = Path(__file__).resolve().parent
DAY = date(2019, 6, 28)


def build_archive(data: Path, root: Path, frame_stride: int = 1) -> Path:
    clips = sorted(data.glob("jamcam_labelled/videos/*.mp4")) + sorted(data.glob("jamcam_clips/*.mp4"))
    for i, clip in enumerate(clips):
        cam = clip.stem.split("_")[-1].split("-")[0]
        folder = root / "archive" / f"{DAY}" / cam
        folder.mkdir(parents=True, exist_ok=True)
        # copies, not symlinks: the manifest resolves links, and the originals' names carry no date
        shutil.copyfile(clip, folder / f"{DAY}_13-{i:02d}-00.000000_{cam}.mp4")
    manifest = yaml.safe_load((HERE.parent / "data_manifest.yaml").read_text())
    manifest["camera_metadata"] = {k: str((HERE.parent / v).resolve()) for k, v in manifest["camera_metadata"].items()}
    manifest["clips"] = {"archive_root": str(root / "archive"), "glob": "**/*.mp4"}
    manifest.setdefault("detector", {})["frame_stride"] = frame_stride
    path = root / f"data_manifest_stride{frame_stride}.yaml"
    path.write_text(yaml.safe_dump(manifest))
    return path


def time_engine(manifest, engine: str, stride: int, tmp: Path, args) -> tuple:
    """One nightly run into a fresh folder: (label, clips done, failed, wall s, clips/min, frames, stage seconds,
    task seconds)."""
    from topview.batch.nightly import run_nightly

    out = tmp / f"out-{engine}-stride{stride}"
    t0 = time.perf_counter()
    entries = []
    result = run_nightly(manifest, DAY, out, engine=engine, workers=args.workers,
                         options={"max_frames": args.max_frames}, progress=entries.append)
    wall = time.perf_counter() - t0
    done = [e for e in entries if e["status"] == "done"]
    stage = {k: float(np.sum([e["times"][k] for e in done])) for k in
             ("decode_s", "detect_s", "track_s", "geometry_s", "write_s")}
    frames = sum(e["times"]["frames"] for e in done)
    return (f"{engine}/{stride}", len(done), result.failed, wall, 60 * len(done) / wall, frames, stage,
            float(np.sum([e["seconds"] for e in done])))


def main(argv: list[str] | None = None) -> int:
    from topview.io.manifest import load_manifest

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, default=HERE.parent.parent / "shared/data")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--engines", nargs="+", default=["local", "ray"])
    ap.add_argument("--max-frames", type=int, default=None)
    ap.add_argument("--frame-strides", nargs="+", type=int, default=[1],
                    help="detector.frame_stride values to compare (e.g. 1 3), each with every engine")
    args = ap.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for stride in args.frame_strides:
            shutil.rmtree(Path(tmp) / "archive", ignore_errors=True)
            manifest = load_manifest(build_archive(args.data, Path(tmp), stride))
            rows += [time_engine(manifest, engine, stride, Path(tmp), args) for engine in args.engines]
    print(f"{'engine/stride':<13} {'clips':>5} {'failed':>6} {'wall s':>7} {'clips/min':>9} {'frames':>7}  "
          f"per-clip seconds by stage (mean): decode / detect / track / geometry / write / task total")
    for engine, n, failed, wall, cpm, frames, stage, total in rows:
        per = " / ".join(f"{stage[k] / max(n, 1):.2f}" for k in stage)
        print(f"{engine:<13} {n:>5} {failed:>6} {wall:7.1f} {cpm:9.2f} {frames:>7}  {per} / {total / max(n, 1):.2f}")
    for row in rows[1:]:
        print(f"ratio {row[0]} / {rows[0][0]} clips per minute: {row[4] / rows[0][4]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
