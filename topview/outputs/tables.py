"""Track tables to disk: ``tracks.parquet`` (one row per observation) and ``tracks.mot.txt`` (MOT format)."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from topview.io.mot import write_mot
from topview.outputs.atomic import atomic_path


def write_tracks_parquet(tracks: pd.DataFrame, path: Path | str, metadata: dict[str, str] | None = None) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pandas(tracks, preserve_index=False)
    if metadata:
        table = table.replace_schema_metadata({**(table.schema.metadata or {}),
                                               **{k.encode(): str(v).encode() for k, v in metadata.items()}})
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)


def write_tracks_mot(tracks: pd.DataFrame, path: Path | str) -> None:
    with atomic_path(path) as tmp:
        write_mot(tmp, tracks["frame"].to_numpy(), tracks["track_id"].to_numpy(),
                  tracks[["x1", "y1", "x2", "y2"]].to_numpy(), tracks["score"].to_numpy())
