"""``topview nightly --dry-run``: what a night would do, without running it.

Before a city-scale night an operator wants to know, per camera, how many of the day's clips will run and how many
are done already (a resumed night skips them), whether its road users will reach the map (a heading, a road bearing
or a survey in a map CRS: TfL publishes none) and which camera model its clips get. Nothing is decoded: the plan
reads the manifest, the file names and the clips' bytes (their sha256, for the resume check), so it costs seconds,
and it decides with the functions the night itself uses.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from datetime import date
from pathlib import Path

import pandas as pd

from topview.batch.tasks import clip_keys
from topview.camera.select import camera_mode
from topview.geo.heading import compass_disagreement
from topview.io.manifest import Camera, Manifest

#: what the day report does with a camera's road users when they cannot be placed on the map
OFF_MAP = "off the map: counted in its own BEV metres"


def map_placement(camera: Camera | None) -> str:
    """How the night will place the camera's road users on the map, in the order the pipeline tries
    (:func:`topview.pipeline.geometry_stage`): a survey in a map CRS, the manifest's heading, a road bearing with
    each clip's measured road direction (and, on a one-way road, its vehicles' way); else (no heading, no
    position, or an unknown camera) not at all."""
    cal = camera.calibration if camera is not None else None
    if cal is not None and cal.ground_crs is not None:
        return f"survey in {cal.ground_crs}"
    if camera is None:
        return f"{OFF_MAP} (camera not in the manifest or TfL's metadata)"
    if not camera.has_position:
        return f"{OFF_MAP} (no lat/lon)"
    if camera.heading_deg is not None:
        doubt = compass_disagreement(camera.heading_deg, camera.view)
        return f"heading_deg {camera.heading_deg:g}" + (f" ({doubt})" if doubt else "")
    if cal is not None and cal.road_bearing_deg is not None:
        if camera_mode(cal) == "paper":  # its trapezoid measures no road direction to turn the bearing by
            return f"{OFF_MAP} (a road bearing needs a metric or surveyed camera, not paper mode)"
        if cal.road_bearing_of == "traffic":
            return f"one-way traffic bearing {cal.road_bearing_deg:g} + each clip's road direction and vehicles' way"
        return f"road bearing {cal.road_bearing_deg:g} along the view + each clip's road direction"
    return f"{OFF_MAP} (no heading)"


def calibration_source(camera: Camera | None) -> str:
    """The camera model the camera's clips get (:func:`topview.camera.select.camera_mode`)."""
    cal = camera.calibration if camera is not None else None
    mode = camera_mode(cal)
    if mode == "explicit":
        return (f"survey, {len(cal.image_points)} points" if cal is not None and cal.image_points
                else "surveyed homography")
    if mode == "paper":
        return f"paper (z {cal.z or 1.0:g}, x {cal.x or 0.0:g})"
    if cal is not None and cal.has_metric_camera:
        return f"saved metric camera ({cal.pooled_over() or 'pooled over 1 clip'}; other views alone)"
    return "automatic metric"


@dataclass
class NightPlan:
    day: date
    #: one row per clip: clip, camera_id, action (run / done / empty file / unreadable), placement, calibration
    clips: pd.DataFrame
    problems: list[str] = field(default_factory=list)

    @property
    def exit_code(self) -> int:
        """As the night would end: 1 where a clip is certain to fail or a camera entry is left out, else 0."""
        bad = self.clips["action"].isin(["empty file", "unreadable"]).any() if len(self.clips) else False
        return 1 if bad or self.problems else 0

    def cameras(self) -> pd.DataFrame:
        """Per camera: its clips of the day, how many would run and how many are done, and how it is mapped."""
        if self.clips.empty:
            return pd.DataFrame(columns=["camera_id", "name", "clips", "run", "done", "other", "placement",
                                         "calibration"])
        c = self.clips.assign(camera_id=self.clips["camera_id"].fillna("?"))
        out = c.groupby("camera_id", sort=True).agg(
            name=("name", "first"), clips=("clip", "size"), run=("action", lambda a: int((a == "run").sum())),
            done=("action", lambda a: int((a == "done").sum())), placement=("placement", "first"),
            calibration=("calibration", "first")).reset_index()
        out.insert(5, "other", out["clips"] - out["run"] - out["done"])
        return out


def plan_night(manifest: Manifest, clips: list[Path], day: date, out: Path | str, options: dict) -> NightPlan:
    """The plan of ``topview nightly`` over ``clips`` (the day's, :func:`~topview.batch.nightly.clips_for_day`)
    into ``out``, with the night's ``options`` (:func:`~topview.batch.nightly.night_options`: they are part of
    each clip's configuration key, so the resume check needs the same ones)."""
    table = manifest.camera_table()
    rows = []
    for clip in clips:
        camera_id = manifest.clip_camera_id(clip)
        camera = table.get(camera_id) if camera_id else None
        row = {"clip": str(clip), "camera_id": camera_id, "name": camera.name if camera is not None else "",
               "placement": map_placement(camera), "calibration": calibration_source(camera)}
        try:
            if Path(clip).stat().st_size == 0:
                rows.append(row | {"action": "empty file"})
                continue
            keys = clip_keys(manifest, clip, Path(out) / "runs", options)
        except OSError as err:
            rows.append(row | {"action": "unreadable", "error": f"{type(err).__name__}: {err}"})
            continue
        rows.append(row | {"action": "done" if keys.done else "run", "out_dir": str(keys.out_dir)})
    columns = ["clip", "camera_id", "name", "action", "placement", "calibration", "out_dir", "error"]
    frame = pd.DataFrame(rows).reindex(columns=columns)
    return NightPlan(day, frame, [problem for _, problem in manifest.camera_problems])
