"""Tracks + a calibrated camera -> Observations: orientation, 3D boxes, BEV metres, speed, map coordinates.

All per-observation work is columnar (groupby shifts, batched box fits); the only loop is over tracks, for the
paper's Algorithm 1 (each track's own trajectory against each of its boxes).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd

from topview.camera.calibrate import direction_rel_error
from topview.camera.steady import frames_in
from topview.camera.visible import MAX_GROUND_M_PER_PX, ground_m_per_px
from topview.classes import MAX_SPEED_MPS
from topview.frame_edge import cut_sides
from topview.geometry.box3d import box_corners_world, fit_boxes, project_corners
from topview.geometry.box3d import class_sizes as class_sizes_for
from topview.geometry.orientation import orientations

STATIONARY_MPS = 0.5
SMOOTH_FRAMES = 12  # velocity over +-12 frames (about a second at 25 fps)
MEDIAN_FRAMES = 9  # positions are median-filtered first: detector boxes jitter by a metre at 40 m
IMPLAUSIBLE = "road direction (speed implausible)"
STILL_IN_IMAGE = "road direction (speed unknown, box still in the image)"
#: a row seen while the camera showed another view than the calibrated one (it moved during the clip)
OTHER_VIEW = "none (another view: the camera moved)"
#: a clip with more than this share of its measured speeds implausible warns that its calibration is wrong
IMPLAUSIBLE_WARN_SHARE = 0.05
#: how fast people walk: the median over walkers of each one's median speed is 1.52 and 1.50 m/s on ETH's and
#: Hotel's annotated tracks (339 and 302 walkers, Zurich; quartiles 1.35-1.69 and 1.25-1.70), and crowds and
#: shoppers walk slower. A clip whose walkers' median lies outside this band, over at least MIN_WALKERS of them,
#: warns that its distances along their paths are off: the focal length or the height, not the people
WALKING_BAND_MPS = (0.9, 2.0)
WALKING_MPS = 1.5  # the reference a warning measures how far off the clip's scale looks against
MIN_WALKERS = 5


def _bottom_centres(boxes: np.ndarray) -> np.ndarray:
    """(N, 2) bottom-centre pixel of each (x1, y1, x2, y2) box: where a road user meets the ground."""
    return np.column_stack([(boxes[:, 0] + boxes[:, 2]) / 2, boxes[:, 3]])


def _orientations(track_id: np.ndarray, boxes: np.ndarray, vp_x: float, width: float) -> np.ndarray:
    """Algorithm 1 per observation; rows sorted by track and frame (the trajectory's order)."""
    centre = np.column_stack([(boxes[:, 0] + boxes[:, 2]) / 2, (boxes[:, 1] + boxes[:, 3]) / 2])
    return orientations(track_id, centre, boxes, vp_x, width)


def _cut_sides(obs: pd.DataFrame, calibration) -> np.ndarray:
    """(N, 4) bool: which sides (x1, y1, x2, y2) of each box the frame's edge cuts (in frame pixels). A cut side
    is the frame's, not the road user's: a cut bottom stands still while the road user drives on (JamCam 07355:
    a car entering at the bottom edge read as stationary for 48 frames)."""
    lens = getattr(calibration, "lens", None)
    cam = getattr(calibration, "camera", None)
    w, h = (lens.width, lens.height) if lens is not None else (
        (cam.width, cam.height) if cam is not None else (calibration.width, calibration.height))
    return cut_sides(obs, w, h)


def _windowed_rates(track_id: np.ndarray, values: np.ndarray, usable: np.ndarray, t_s: np.ndarray,
                    fps: float) -> np.ndarray:
    """(N, m) rates of change (per second) of the columns of ``values`` (rows sorted by track and frame), from
    their ``usable`` rows only: median-filtered over :data:`MEDIAN_FRAMES` and differenced over
    +-:data:`SMOOTH_FRAMES`; NaN where a row has no full window in its track (near its ends and gaps)."""
    cols = [f"v{i}" for i in range(values.shape[1])]
    g = pd.DataFrame(np.where(usable[:, None], values, np.nan), columns=cols)
    g["t"], g["id"] = np.where(usable, t_s, np.nan), track_id
    # the times filtered alike: near a track's ends (and gaps) the centred window is one-sided, so a filtered
    # position is some frames inward of its own; paired with its own time it shortened the chord to the next
    # one (the synthetic scenes' speeds under the true camera came out 10% slow over a track's first and last
    # 12 frames, 2-4% overall); paired with its window's median time it is the position at that time
    cols.append("t")
    for col in cols:
        g[col] = (g.groupby("id")[col].rolling(MEDIAN_FRAMES, center=True, min_periods=1).median()
                  .reset_index(level=0, drop=True))
    g.loc[~usable, cols] = np.nan  # the median may reach into an unusable row from its neighbours: not its own
    grp = g.groupby("id")
    k = SMOOTH_FRAMES
    own = g[cols].to_numpy()
    ahead, behind = grp[cols].shift(-k).to_numpy(), grp[cols].shift(k).to_numpy()
    ahead = np.where(np.isnan(ahead[:, -1:]), own, ahead)  # a missing end: this row's own
    behind = np.where(np.isnan(behind[:, -1:]), own, behind)
    d = ahead - behind
    full = d[:, -1] >= 2 * k / fps * 0.99
    rates = np.full((len(g), len(cols) - 1), np.nan)
    rates[full] = d[full, :-1] / d[full, -1:]
    return rates


def _velocities(obs: pd.DataFrame, ground: np.ndarray, usable: np.ndarray, fps: float) -> tuple[np.ndarray, ...]:
    """Ground velocity (vx, vy) per observation (rows sorted by track and frame) from the ``usable`` ground
    points (:func:`_windowed_rates`). Near a track's ends, and where its box is cut by the frame's edge, the
    window is short or missing: there the nearest full-window velocity of the track is used; a track with no full
    window takes its mean velocity over what it shows (at least :data:`MEDIAN_FRAMES` frames), else NaN. The
    third array says which rows have a full window of their own (the rest borrow)."""
    track_id = obs["track_id"].to_numpy()
    g = pd.DataFrame({"id": track_id, "x": np.where(usable, ground[:, 0], np.nan),
                      "y": np.where(usable, ground[:, 1], np.nan), "t": np.where(usable, obs["t_s"], np.nan)})
    mean_v = _mean_velocity(g).reindex(g["id"]).to_numpy()  # for tracks with no full window (below)
    v = _windowed_rates(track_id, ground, usable, obs["t_s"].to_numpy(float), fps)
    own = np.isfinite(v).all(1)
    v = pd.DataFrame(v, columns=["vx", "vy"]).groupby(track_id).ffill().groupby(track_id).bfill().to_numpy()
    out = np.where(np.isnan(v), mean_v, v)
    return out[:, 0], out[:, 1], own


def _image_speed_bound(obs: pd.DataFrame, cut: np.ndarray, m_per_px: np.ndarray, fps: float) -> np.ndarray:
    """How fast (m/s) each road user can be moving, from its box's own motion in the image: the fastest of the
    box's sides the frame's edge does not cut (px/s, over the windows of the velocities; at least two sides), with
    a pixel's rounding added (one pixel a window: a car driving toward the horizon moves under a pixel a second
    there, and its whole-pixel box stands still), times the ground metres a pixel down the image spans at its
    foot, which overstates a sideways move beyond about the camera height's range. So it can say stationary only
    where a pixel a second is under 0.5 m/s of ground. It decides where the ground speed cannot: a parked car cut
    by the frame's edge has no usable ground point, yet its box stands still. The nearest full window of the
    track counts near its ends; NaN where it has none."""
    track_id = obs["track_id"].to_numpy()
    boxes, t_s = obs[["x1", "y1", "x2", "y2"]].to_numpy(float), obs["t_s"].to_numpy(float)
    rates = np.column_stack([_windowed_rates(track_id, boxes[:, [i]], ~cut[:, i], t_s, fps)[:, 0]
                             for i in range(4)])
    fastest = np.nanmax(np.where(np.isfinite(rates), np.abs(rates), -np.inf), axis=1)
    fastest[np.isfinite(rates).sum(1) < 2] = np.nan
    fastest = pd.Series(fastest).groupby(track_id).ffill().groupby(track_id).bfill().to_numpy()
    return (fastest + fps / (2 * SMOOTH_FRAMES)) * m_per_px


def _mean_velocity(g: pd.DataFrame) -> pd.DataFrame:
    """Per track (``id``), the least-squares velocity of its points (``x, y`` over ``t``; NaN rows skipped),
    where it has at least :data:`MEDIAN_FRAMES` of them (NaN else): the velocity of a track too short, or too
    often cut by the frame's edge, for the windowed one."""
    centred = g[["t", "x", "y"]] - g.groupby("id")[["t", "x", "y"]].transform("mean")
    t = centred["t"]
    s = pd.DataFrame({"id": g["id"], "n": g["t"].notna().astype(int), "tt": t * t, "tx": t * centred["x"],
                      "ty": t * centred["y"]}).groupby("id").sum(min_count=1)
    enough = (s["n"] >= MEDIAN_FRAMES) & (s["tt"] > 0)
    return pd.DataFrame({"vx": (s["tx"] / s["tt"]).where(enough), "vy": (s["ty"] / s["tt"]).where(enough)})


def build_observations(tracks: pd.DataFrame, calibration, fps: float, vp_x: float,
                       class_sizes: dict | None = None,
                       view_frames: list[tuple[int, int]] | None = None) -> pd.DataFrame:
    """Add geometry columns to a Tracks table (a new DataFrame; the input is not modified); ``class_sizes``: the
    3D box sizes per class over the defaults (:func:`~topview.geometry.box3d.class_sizes`).

    ``calibration`` is a metric :class:`Calibration` (3D boxes are fitted) or a homography camera (paper /
    explicit mode where no pinhole fits the survey: no 3D camera, so the ground point is the box's bottom centre
    and there are no 3D corners). A surveyed camera (``ground_frame``) is fitted in its own BEV like any other
    (``x_m, y_m``, footprints and headings: origin under the camera, +y along its view) and its road users'
    places in the survey's frame are added as ``survey_x_m, survey_y_m``.
    A metric camera with a ``lens`` works on its undistorted canvas: the boxes are moved onto it
    (``vp_x`` is a canvas x then) and the 3D corners brought back to the frame's pixels.

    ``ground_m_per_px`` says how precise each BEV position is (:func:`ground_m_per_px`). Speeds are measured
    only from ground points within :data:`MAX_GROUND_M_PER_PX`, and a speed faster than the road user's class can
    move is left unknown (``heading_source`` says "speed implausible").
    ``view_frames`` ((first, last) spans): the frames of the view the calibration belongs to, where the camera moved
    during the clip (:mod:`topview.camera.steady`); the rows outside them get no ground position, speed or 3D box
    (``heading_source`` says :data:`OTHER_VIEW`).
    """
    frame = getattr(calibration, "ground_frame", None)
    if frame is not None:  # a surveyed camera: fitted in its own BEV; its survey's coordinates beside
        obs = build_observations(tracks, dataclasses.replace(calibration, ground_frame=None), fps, vp_x, class_sizes,
                                 view_frames)
        xy = frame.from_bev(obs[["x_m", "y_m"]].to_numpy(float))
        obs["survey_x_m"], obs["survey_y_m"] = xy[:, 0], xy[:, 1]
        return obs
    obs = tracks.sort_values(["track_id", "frame"], kind="stable").reset_index(drop=True)
    cam = getattr(calibration, "camera", None)
    lens = getattr(calibration, "lens", None)
    width = cam.width if cam is not None else calibration.width
    boxes = obs[["x1", "y1", "x2", "y2"]].to_numpy(float)
    frame_foot = _bottom_centres(boxes)
    if lens is not None:
        boxes = lens.boxes_to_canvas(boxes)
        ground0 = calibration.canvas_to_ground(_bottom_centres(boxes))
    else:
        ground0 = calibration.to_ground(frame_foot)
    other_view = np.zeros(len(obs), bool) if view_frames is None else ~frames_in(obs["frame"].to_numpy(), view_frames)
    ground0[other_view] = np.nan  # seen from another view than the calibrated one: nowhere known on the ground
    valid = np.isfinite(ground0).all(1)
    # a pixel of the frame, where the detector's box bottom jitters, in ground metres: speeds use the precise points
    m_per_px = ground_m_per_px(calibration.to_ground, frame_foot, None if lens is not None else ground0)
    m_per_px[other_view] = np.nan
    metric = getattr(calibration, "mode", "") != "paper"  # the paper's BEV units are no metres
    precise = (m_per_px <= MAX_GROUND_M_PER_PX) | (not metric)
    cut = _cut_sides(obs, calibration)
    vx, vy, measured_here = _velocities(obs, ground0, valid & ~cut.any(1) & precise, fps)
    speed = np.hypot(vx, vy)  # NaN where a track shows too little to measure it
    implausible = (speed > obs["class"].map(MAX_SPEED_MPS).fillna(np.inf).to_numpy(float)) & metric & ~other_view
    speed[implausible] = np.nan
    vx[implausible] = vy[implausible] = np.nan
    # where the ground speed is unknown (a cut box, a point beyond the precision, an implausible speed), a box
    # that stands still in the image still says stationary
    bound = _image_speed_bound(obs, cut, m_per_px, fps) if metric else np.full(len(obs), np.nan)
    # ... and where the speed is borrowed from elsewhere on the track (its ends, its cut or occluded stretches)
    # and the box, here, says otherwise (a synthetic parked car, cut by the frame's edge but for 10 frames where a
    # passing car hid its foot, read 11.9 m/s over those 10 frames, and that for all its 223). On the 12 synthetic
    # scenes (metric, automatic) the two took the F1 of "stationary" within 40 m from 0.89 to 0.95 (recall 0.81 ->
    # 0.91, precision 0.99), at every range from 0.82 to 0.85
    still_in_image = (np.isnan(speed) | (~measured_here & (speed >= STATIONARY_MPS))) & (bound < STATIONARY_MPS)
    still_in_image &= ~other_view
    speed[still_in_image | other_view] = np.nan  # (another view's rows could borrow their track's speed)
    vx[still_in_image] = vy[still_in_image] = np.nan
    stationary = (speed < STATIONARY_MPS) | still_in_image
    road_yaw = np.radians(calibration.evidence.get("road_yaw_deg") or 0.0)
    heading = np.where(stationary | np.isnan(speed), road_yaw, np.arctan2(vx, vy))
    heading[other_view] = np.nan
    # 3D boxes of class size, fitted inside the 2D boxes, with the camera's scale fixed
    size = class_sizes_for(obs["class"], class_sizes)
    xy = np.full((len(obs), 2), np.nan)
    corners_px = np.full((len(obs), 8, 2), np.nan)
    footprint = np.full((len(obs), 4, 2), np.nan)
    if cam is None:
        xy = ground0.copy()
    elif valid.any():
        P = cam.P
        # a side cut by the frame's edge does not bound the road user: the fit leaves it out (synthetic clips,
        # true camera, within 20 m: cut boxes were placed 2.4 m off in the median, whole ones 0.07 m)
        fit_xy, _, _ = fit_boxes(P, boxes[valid], heading[valid], size[valid], ground0[valid], fit_scale=False,
                                 cut=cut[valid])
        corners = box_corners_world(fit_xy, heading[valid], size[valid])
        xy[valid] = fit_xy
        px = project_corners(P, corners)
        corners_px[valid] = px if lens is None else lens.to_frame(px.reshape(-1, 2)).reshape(px.shape)
        footprint[valid] = corners[:, :4, :2]
    obs["orientation"] = _orientations(obs["track_id"].to_numpy(), boxes, vp_x, width)
    obs["heading_deg"] = np.degrees(heading)
    obs["heading_source"] = np.select(
        [other_view, stationary & ~still_in_image, implausible, still_in_image, np.isnan(speed)],
        [OTHER_VIEW, "road direction (stationary)", IMPLAUSIBLE, STILL_IN_IMAGE, "road direction (speed unknown)"],
        "track")
    obs["x_m"], obs["y_m"] = xy[:, 0], xy[:, 1]
    obs["corners_px"] = list(corners_px.reshape(-1, 16))
    obs["footprint_m"] = list(footprint.reshape(-1, 8))
    obs["length_m"], obs["width_m"], obs["height_m"] = size[:, 0], size[:, 1], size[:, 2]
    obs["ground_m_per_px"] = m_per_px if metric else np.nan  # unknown in the paper's BEV units
    obs["speed_mps"] = speed
    # how far the speed can be off: the calibration's stated errors in the direction of travel
    ev = calibration.evidence
    obs["speed_rel_error"] = np.where(np.isnan(speed), np.nan, direction_rel_error(
        ev.get("scale_rel_error"), ev.get("focal_rel_error"), heading - road_yaw, ev.get("along_road_share", 0.0)))
    obs["stationary"] = stationary
    return obs.sort_values(["frame", "track_id"], kind="stable").reset_index(drop=True)


def speed_check(obs: pd.DataFrame) -> dict:
    """How many observations had a ground speed measured, and how many of those were faster than their class
    can move (:data:`~topview.classes.MAX_SPEED_MPS`; their speed is NaN): a share of them says the calibration is
    wrong, since real traffic keeps to real speeds."""
    implausible = int((obs["heading_source"] == IMPLAUSIBLE).sum())
    measured = int(obs["speed_mps"].notna().sum()) + implausible
    return {"measured": measured, "implausible": implausible,
            "implausible_share": implausible / measured if measured else 0.0}


def walking_check(obs: pd.DataFrame) -> dict:
    """How fast the clip's people walk under its calibration: the median over walking people (tracks of class
    person with a measured speed while not stationary) of each one's median speed, and how many there are. An
    independent check of the scale along their paths, where no size is known (see :data:`WALKING_BAND_MPS`)."""
    moving = obs[(obs["class"] == "person") & obs["speed_mps"].notna() & ~obs["stationary"].astype(bool)]
    per_person = moving.groupby("track_id")["speed_mps"].median()
    median = float(per_person.median()) if len(per_person) else None
    return {"walkers": int(len(per_person)), "walking_mps": median,
            "walking_off": bool(len(per_person) >= MIN_WALKERS and outside_walking_band(median))}


def outside_walking_band(walking_mps: float) -> bool:
    """Whether people walking at a median ``walking_mps`` say the scale is off (:data:`WALKING_BAND_MPS`)."""
    low, high = WALKING_BAND_MPS
    return not low <= walking_mps <= high


def add_map_coordinates(obs: pd.DataFrame, camera_lon: float | None, camera_lat: float | None,
                        heading_deg: float | None) -> pd.DataFrame:
    """Easting/northing (EPSG:27700) and lon/lat (WGS84) of the BEV positions; NaN without a camera pose."""
    out = obs.copy()
    if camera_lon is not None and camera_lat is not None and heading_deg is not None and len(out):
        from topview.geo.transform import bev_to_bng, bng_to_lonlat

        e, n = bev_to_bng(out["x_m"].to_numpy(), out["y_m"].to_numpy(), camera_lon, camera_lat, heading_deg)
        lon, lat = bng_to_lonlat(e, n)
    else:
        e = n = lon = lat = np.full(len(out), np.nan)
    out["easting"], out["northing"], out["lon"], out["lat"] = e, n, lon, lat
    return out
