"""Read back what ``topview run`` wrote (``<out>/<camera>/<clip>/run.json, tracks.parquet, calibration.json``).

Every problem (a missing or unreadable file, a run without a start time) is reported per run and the run skipped,
so one broken folder never stops a day's report.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass, field
from datetime import date, datetime, timezone
from pathlib import Path

import numpy as np
import pandas as pd

from topview.io.video import start_time_from_name

log = logging.getLogger(__name__)


@dataclass
class RunRecord:
    folder: Path
    camera_id: str
    clip: str
    start_utc: datetime | None
    fps: float
    calibration: dict = field(default_factory=dict)

    @property
    def pose(self) -> tuple[float, float, float] | None:
        """(lon, lat, heading) of the camera when the run could place it on the map."""
        c = self.calibration
        if c.get("camera_lon") is None or c.get("camera_lat") is None or c.get("heading_deg") is None:
            return None
        return float(c["camera_lon"]), float(c["camera_lat"]), float(c["heading_deg"])

    def tracks(self) -> pd.DataFrame:
        return pd.read_parquet(self.folder / "tracks.parquet")

    def visible_area_bev(self):
        """The clip's visible ground as a shapely Polygon in its BEV metres (empty without a camera model)."""
        import shapely

        ring = np.asarray(self.calibration.get("visible_area_bev_m") or [], float).reshape(-1, 2)
        return shapely.Polygon(ring) if len(ring) >= 3 else shapely.Polygon()

    def visible_area_bng(self):
        """The clip's visible ground as a shapely Polygon in EPSG:27700 (empty without a pose or a camera model)."""
        import shapely

        from topview.geo.transform import bev_to_bng

        ring = np.asarray(self.visible_area_bev().exterior.coords, float).reshape(-1, 2)
        if self.pose is None or len(ring) < 3:
            return shapely.Polygon()
        e, n = bev_to_bng(ring[:, 0], ring[:, 1], *self.pose)
        return shapely.Polygon(np.column_stack([e, n]))


def find_runs(out_root: Path | str, on: date | None = None, problems: list[str] | None = None) -> list[RunRecord]:
    """Every finished run under ``out_root`` (optionally only clips that started on ``on``, UTC)."""
    problems = problems if problems is not None else []
    runs = []
    for run_json in sorted(Path(out_root).glob("*/*/run.json")):
        folder = run_json.parent
        try:
            meta = json.loads(run_json.read_text())
        except (OSError, json.JSONDecodeError) as err:
            problems.append(f"{run_json}: unreadable run record ({err}); skipped")
            continue
        if not (folder / "tracks.parquet").exists():
            problems.append(f"{folder}: run.json but no tracks.parquet; skipped")
            continue
        start = meta.get("start_time_utc")
        start = datetime.fromisoformat(start) if start else start_time_from_name(meta.get("clip", folder.name))
        if start is not None and start.tzinfo is None:
            start = start.replace(tzinfo=timezone.utc)
        if on is not None:
            if start is None:
                problems.append(f"{folder}: no clip start time (not in run.json or the file name); "
                                f"cannot tell its date; skipped")
                continue
            if start.date() != on:
                continue
        calibration = {}
        if (folder / "calibration.json").exists():
            try:
                calibration = json.loads((folder / "calibration.json").read_text())
            except json.JSONDecodeError as err:
                problems.append(f"{folder / 'calibration.json'}: unreadable ({err}); no map positions for this clip")
        runs.append(RunRecord(folder, meta.get("camera_id") or folder.parent.name, meta.get("clip", ""), start,
                              float(meta.get("fps") or 0), calibration))
    return runs
