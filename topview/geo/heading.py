"""A camera's view heading (clockwise from north) where the manifest gives no ``heading_deg``: from a road bearing
and the road's direction measured in the view; and a check of any heading against the compass word of TfL's view
text ("South (Earls Court Road)"), which catches a road bearing given the wrong way round.

Why the bearing names the view's direction along the road by default, not the traffic's: most roads carry
traffic both ways, and which way dominates changes from clip to clip (of the real night's two clips of camera
00001.07450 with moving traffic, 4 vehicles went away and none came toward the camera in one, 7 and 10 in the
other), so a heading turned by the dominant traffic flips by 180 degrees between clips of one camera.
"""

from __future__ import annotations

import re

import numpy as np
import pandas as pd

#: on a road the manifest calls one-way (``road_bearing_of: traffic``), the share of the clip's moving vehicles
#: that must go one way for that way to be the traffic's; below it the clip is left off the map
ONE_WAY_MIN_SHARE = 0.75
#: a vehicle track counts toward a direction once it has moved this far along the view (m): a queueing car's
#: jitter says nothing
MIN_ALONG_M = 2.0
#: the classes that keep to the carriageway's direction (people walk both ways on a one-way street)
DIRECTED_CLASSES = ("car", "bus", "truck", "motorcycle", "bicycle")
#: a heading more than this far from the view text's compass word is reported (a compass word names a quarter or
#: an eighth of the circle; further than a right angle is the opposite half of the circle). A hint only: the texts
#: move with the presets. Of the 334 cameras with a compass word both in TfL's 2020 dump and in its 2024 GeoJSON,
#: 173 changed it by more than 45 deg
COMPASS_DISAGREE_DEG = 90.0

_POINT = {"north": 0.0, "south": 180.0, "east": 90.0, "west": 270.0, "n": 0.0, "s": 180.0, "e": 90.0, "w": 270.0}
# words after which a compass word is part of a name or a place, not the view ("North Circular Road", "Gt West Rd",
# "east side", "SW corner")
_PLACE_WORDS = ("rd", "road", "st", "street", "way", "lane", "ave", "avenue", "cross", "circular", "side", "corner",
                "terminal", "end", "ham", "morden")
# a compass word standing for the camera's view: north, south-east, S/East, North East facing, NW. Not the
# carriageway words (N/B, southbound: they name the traffic, which may come toward the camera), not single letters
_COMPASS_RE = re.compile(
    r"(?<![a-z])(?:(north|south|n|s)[\s\-/]*(east|west|e|w)(?![a-z])|(north|south|east|west)(?![a-z])"
    r"|(ne|nw|se|sw)(?![a-z]))(?![\s\-/]*b(?:ound)?(?![a-z]))(?![\s\-]*(?:" + "|".join(_PLACE_WORDS) + r")(?![a-z]))")


def view_heading_from_road(road_bearing_deg: float, road_yaw_deg: float) -> float:
    """The view's heading from the bearing of the road in the direction the camera looks along it (toward the road's
    vanishing point) and the road's yaw in the view: that road direction has bearing ``view + road_yaw``."""
    return float((road_bearing_deg - road_yaw_deg) % 360)


def traffic_directions(obs: pd.DataFrame, min_along_m: float = MIN_ALONG_M) -> tuple[int, int]:
    """How many of the clip's moving vehicle tracks go away from the camera (+y in the BEV) and how many come
    toward it, each counted once it has moved ``min_along_m`` along the view."""
    moving = obs[~obs["stationary"] & obs["class"].isin(DIRECTED_CLASSES)]
    if moving.empty:
        return 0, 0
    ends = moving.groupby("track_id")["y_m"]
    dy = (ends.last() - ends.first()).to_numpy()
    return int((dy >= min_along_m).sum()), int((dy <= -min_along_m).sum())


def one_way_heading(traffic_bearing_deg: float, road_yaw_deg: float, away: int, toward: int,
                    min_share: float = ONE_WAY_MIN_SHARE) -> float | None:
    """The view's heading on a one-way road from the traffic's bearing: traffic going away from the camera travels
    toward the road's vanishing point, traffic coming toward it the other way. None where fewer than ``min_share``
    of the moving vehicles agree on a way (or none moves): the clip cannot say which way the camera looks."""
    counted = away + toward
    if counted == 0 or max(away, toward) < min_share * counted:
        return None
    toward_vp = traffic_bearing_deg if away > toward else traffic_bearing_deg + 180.0
    return view_heading_from_road(toward_vp, road_yaw_deg)


def compass_bearing(view_text: str) -> float | None:
    """The bearing (deg) of the first compass word in a TfL view text ("SOUTH - Penton Rise" 180, "S/East" 135,
    "North West facing" 315), or None where it has none ("defaultPresetName", "Camden Rd N/B @ Lyme St")."""
    m = _COMPASS_RE.search(view_text.replace("\\/", "/").lower())
    if m is None:
        return None
    ns, ew, single, pair = m.groups()
    if single:
        return _POINT[single]
    if pair:
        ns, ew = pair[0], pair[1]
    a, b = _POINT[ns], _POINT[ew]
    return float({(0.0, 90.0): 45.0, (0.0, 270.0): 315.0, (180.0, 90.0): 135.0, (180.0, 270.0): 225.0}[(a, b)])


def angle_between_deg(a, b) -> np.ndarray:
    """The unsigned angle between bearings (deg, 0..180), vectorised."""
    return np.abs((np.asarray(a, float) - np.asarray(b, float) + 180.0) % 360.0 - 180.0)


def compass_disagreement(heading_deg: float, view_text: str) -> str | None:
    """A sentence where a heading points into the other half of the circle from the view text's compass word; the
    usual cause is a road bearing given the wrong way round. None where they agree or the text has no compass."""
    word = compass_bearing(view_text or "")
    if word is None or angle_between_deg(heading_deg, word) <= COMPASS_DISAGREE_DEG:
        return None
    return (f"its heading {heading_deg:.0f} deg points {angle_between_deg(heading_deg, word):.0f} deg away from "
            f"what TfL's view text '{view_text}' says ({word:.0f} deg): check heading_deg or "
            "calibration.road_bearing_deg (the road's bearing the way the camera looks along it), unless the text is "
            "from another time than the clip (presets move: half of TfL's compass words changed between its 2020 "
            "and 2024 metadata)")


def heading_from_road_bearing(road_bearing_deg: float, bearing_of: str, road_yaw_deg: float,
                              obs: pd.DataFrame) -> tuple[float | None, str, str | None]:
    """(heading or None, where it came from, a problem to warn of or None) for a clip whose manifest gives a road
    bearing: ``bearing_of`` 'view' (the way the camera looks along the road) or 'traffic' (a one-way road's)."""
    if bearing_of == "view":
        return (view_heading_from_road(road_bearing_deg, road_yaw_deg),
                "road bearing in the manifest (the view along the road) + the measured road direction", None)
    away, toward = traffic_directions(obs)
    heading = one_way_heading(road_bearing_deg, road_yaw_deg, away, toward)
    source = (f"one-way road's traffic bearing in the manifest + the measured road direction + its vehicles' way "
              f"({away} away from the camera, {toward} toward it)")
    if heading is None:
        why = "no vehicle moved along the road" if away + toward == 0 else \
            f"{away} of its moving vehicles go away from the camera and {toward} come toward it"
        return None, source, (f"calibration.road_bearing_of is 'traffic' (a one-way road), but {why}, so the clip "
                              "cannot say which way the camera looks: BEV metres only, no map coordinates. If the "
                              "road carries traffic both ways, give road_bearing_deg the way the camera looks along "
                              "it (road_bearing_of: view)")
    minority = min(away, toward)
    if minority >= 2:
        return heading, source, (f"{minority} of its {away + toward} moving vehicles go against the one-way "
                                 "traffic (calibration.road_bearing_of: traffic): check that the road is one-way")
    return heading, source, None
