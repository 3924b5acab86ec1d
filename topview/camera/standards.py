"""Road-marking standards by country: the painted sizes a still's markings are read against.

A lane width scales a still's lane markings across the road and a broken line's period along it
(:mod:`topview.camera.dashes`), but both are national: a manifest names its country's set once
(``geometry.road_standards: CZ``) instead of typing the patterns. What a manifest gives itself
(``geometry.lane_dashes_m``, ``geometry.lane_width_m``, a camera's ``calibration.lane_width_m``) wins over the set.
Plain data (no numpy, no I/O): the manifest validates against it.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class RoadStandards:
    """One country's painted sizes; ``lane_width_m`` None keeps the tool's default (3.5 m)."""

    dashes_m: tuple[tuple[float, float], ...]  # broken lines, (line, gap) in metres
    lane_width_m: float | None


ROAD_STANDARDS: dict[str, RoadStandards] = {
    # Traffic Signs Manual, chapter 5 (2003), tables 4-1 and 4-2 and para 4.4: centre lines 2 + 4 m (40 mph or
    # less) and 3 + 6 m (over 40), lane lines 1 + 5 m and 2 + 7 m, warning lines 4 + 2 m and 6 + 3 m. Lanes are
    # 3.65 m on trunk roads and often 3.0-3.3 m in towns, so the lane width stays the 3.5 m default
    "GB": RoadStandards(((2.0, 4.0), (3.0, 6.0), (1.0, 5.0), (2.0, 7.0), (4.0, 2.0), (6.0, 3.0)), None),
    # Czech broken lines (V 2a: gaps twice the dashes, 3 + 6 m and on motorways 6 + 12 m; V 2b guide lines
    # 1.5 + 1.5 m, TP 133) and motorway lanes of 3.75 m (CSN 73 6101), quoted from memory: the standards are not
    # available offline. Under BrnoCompSpeed's truth-fitted calibrations the D1's dashes measure 9.1, 3.1 and
    # 17.5-17.8 m from start to start and its neighbouring markings 3.46-4.25 m apart (median 3.84 m)
    "CZ": RoadStandards(((3.0, 6.0), (6.0, 12.0), (1.5, 1.5)), 3.75),
}
