"""Tables to disk: ``tracks.parquet`` (one row per observation), ``tracks.mot.txt`` (MOT format) and the CSVs
an analyst opens in a spreadsheet."""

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


#: decimals a CSV keeps per column, by the unit its name ends in: a centimetre, a hundredth of a second or of a
#: m/s, 0.1 m of lon / lat; sums of sample periods otherwise print as 80.08000000002357
CSV_DECIMALS = {"lon": 6, "lat": 6, "easting": 2, "northing": 2}
CSV_SUFFIX_DECIMALS = (("_m2", 1), ("_m", 2), ("_s", 2), ("_mps", 2), ("_deg", 2), ("_rel_error", 3),
                       ("confidence", 3), ("_share", 3), ("_spread", 3))


def csv_decimals(columns) -> dict[str, int]:
    """Column -> decimals (:data:`CSV_DECIMALS`, then :data:`CSV_SUFFIX_DECIMALS`); columns of no known unit
    (counts, names, ids) are left out, so left as they are."""
    out = {}
    for c in columns:
        decimals = CSV_DECIMALS.get(c)
        if decimals is None:
            decimals = next((d for suffix, d in CSV_SUFFIX_DECIMALS if str(c).endswith(suffix)), None)
        if decimals is not None:
            out[c] = decimals
    return out


def write_csv(df: pd.DataFrame, path: Path | str) -> Path:
    """``df`` as CSV, its measured columns rounded to their unit's useful decimals (:func:`csv_decimals`), written
    atomically. Camera ids such as ``00001.03601`` look like numbers: read them back with
    ``pd.read_csv(path, dtype={"camera_id": str})``."""
    floats = [c for c in df.columns if pd.api.types.is_float_dtype(df[c])]
    with atomic_path(path) as tmp:
        df.round(csv_decimals(floats)).to_csv(tmp, index=False)
    return Path(path)
