"""The labelled JamCam clips run through the pipeline as ``topview run`` runs them, for the evaluations that set
its outputs beside the annotators' (the stationary flag, the vehicles' sizes, the counts)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pandas as pd


def annotated_runs(data: Path, manifest: Path, out: Path | str,
                   max_frames: int | None = None) -> Iterator[tuple[Path, Path, Path]]:
    """``(clip, its annotations' attributes CSV, its run folder)`` for each clip under ``data/videos`` that has
    annotations (``data/mot_gt/<stem>_attrs.csv``), run into ``out`` (``--no-rerun``). A clip without
    annotations, or one the pipeline fails on, is named and skipped."""
    from topview.cli import main as cli

    for video in sorted((Path(data) / "videos").glob("*.mp4")):
        attrs = Path(data) / "mot_gt" / f"{video.stem}_attrs.csv"
        if not attrs.exists() or pd.read_csv(attrs).empty:
            print(f"  {video.name}: no annotations, skipped")
            continue
        args = ["run", str(video), "--manifest", str(manifest), "--out", str(out), "--no-rerun", "-q"]
        if cli(args + (["--max-frames", str(max_frames)] if max_frames else [])) != 0:
            print(f"  {video.name}: the pipeline failed, skipped")
            continue
        yield video, attrs, next(Path(out).glob(f"*/{video.stem}"))
