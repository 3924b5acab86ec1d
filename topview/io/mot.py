"""MOT-Challenge text files: ``frame,id,x,y,w,h,score,class,-1,-1`` (frame and id 1-based, top-left x,y, px)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

MOT_COLUMNS = ["frame", "id", "x", "y", "w", "h", "score", "c7", "c8", "c9"]


def read_mot(path: Path | str) -> pd.DataFrame:
    """Rows of a MOT file as ``frame`` (0-based), ``track_id``, ``x1..y2`` (px), ``score``, ``mot_class``.

    An empty file is a valid clip with nothing annotated and gives an empty table.
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: MOT file does not exist")
    if path.stat().st_size == 0:
        table = pd.DataFrame(np.zeros((0, 10)), columns=MOT_COLUMNS)
    else:
        table = pd.read_csv(path, header=None)
        if table.shape[1] < 6:
            raise ValueError(f"{path}: expected at least 6 comma-separated columns (frame,id,x,y,w,h), "
                             f"got {table.shape[1]}")
        table = table.reindex(columns=range(10), fill_value=-1)
        table.columns = MOT_COLUMNS
    out = pd.DataFrame({
        "frame": table["frame"].astype(np.int64) - 1,
        "track_id": table["id"].astype(np.int64),
        "x1": table["x"].astype(float),
        "y1": table["y"].astype(float),
        "x2": (table["x"] + table["w"]).astype(float),
        "y2": (table["y"] + table["h"]).astype(float),
        "score": table["score"].astype(float),
        "mot_class": table["c7"].astype(np.int64),
    })
    if (out["frame"] < 0).any():
        raise ValueError(f"{path}: MOT frames are 1-based; found frame {int(out['frame'].min()) + 1}")
    return out


def write_mot(path: Path | str, frame: np.ndarray, track_id: np.ndarray, xyxy: np.ndarray,
              score: np.ndarray) -> None:
    """Write tracker output; ``frame`` is 0-based here and 1-based in the file, ids must already be >= 1."""
    xyxy = np.asarray(xyxy, dtype=float).reshape(-1, 4)
    table = pd.DataFrame({
        "frame": np.asarray(frame) + 1, "id": np.asarray(track_id),
        "x": xyxy[:, 0], "y": xyxy[:, 1], "w": xyxy[:, 2] - xyxy[:, 0], "h": xyxy[:, 3] - xyxy[:, 1],
        "score": np.asarray(score, dtype=float), "a": -1, "b": -1, "c": -1,
    }).sort_values(["frame", "id"], kind="stable")
    table.to_csv(path, header=False, index=False, float_format="%.2f")
