"""How many road users of each class a camera saw, per UTC hour and over the day: the traffic counts a transport
planner starts from. They count tracks after cleaning (a road user stitched from fragments counts once), in the
clips of that hour: a sample of the hour (TfL's clips last about 10 s), not a full count, and a floor where the
detector misses road users (about half of JamCam's people, docs/accuracy.md)."""

from __future__ import annotations

from datetime import datetime

import pandas as pd

from topview.analytics.kinematics import track_key
from topview.analytics.proximity import EPOCH, utc_hours

#: the count field of each class; people are counted beside the contacts (``people_observed``)
OBSERVED_FIELDS = {"car": "cars_observed", "bus": "buses_observed", "truck": "trucks_observed",
                   "motorcycle": "motorcycles_observed", "bicycle": "bicycles_observed"}


def observed_by_class(pos: pd.DataFrame) -> dict[str, int]:
    """Field -> distinct road users of that class in ``pos`` (every field, 0 where none was seen)."""
    seen = pos.assign(key=track_key(pos)).groupby("class")["key"].nunique() if len(pos) else pd.Series(dtype=int)
    return {field: int(seen.get(cls, 0)) for cls, field in OBSERVED_FIELDS.items()}


def hourly_observed(pos: pd.DataFrame, origin_utc: datetime = EPOCH) -> pd.DataFrame:
    """Per camera and UTC hour (``camera_id, hour_start_utc``), the distinct road users of each class seen
    (:data:`OBSERVED_FIELDS`); a road user seen in two hours counts in both."""
    fields = list(OBSERVED_FIELDS.values())
    wanted = pos[pos["class"].isin(list(OBSERVED_FIELDS))]
    if "camera_id" not in wanted:  # one camera's table, as hourly_counts takes it
        wanted = wanted.assign(camera_id="")
    if not len(wanted):
        return pd.DataFrame({"camera_id": pd.Series(dtype=object),
                             "hour_start_utc": pd.Series(dtype="datetime64[ns, UTC]"),
                             **{f: pd.Series(dtype="int64") for f in fields}})
    wanted = wanted.assign(hour=utc_hours(wanted["t_s"], origin_utc), key=track_key(wanted),
                           field=wanted["class"].map(OBSERVED_FIELDS))
    table = wanted.groupby(["camera_id", "hour", "field"])["key"].nunique().unstack("field")
    table = table.reindex(columns=fields).fillna(0).astype("int64").reset_index()
    table.insert(1, "hour_start_utc", pd.Timestamp(EPOCH) + pd.to_timedelta(table.pop("hour") * 3600, unit="s"))
    return table
