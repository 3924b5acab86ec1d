"""Metric camera from the road VP, the horizon, a second VP when there is one, and known object sizes.

No hand tuning: focal length from the road VP and the vertical VP, else a second horizontal VP, else a 45-degree
field-of-view prior; roll and tilt from the horizon; the scale (camera height) from class-sized 3D boxes (people
0.3 x 0.5 x 1.7 m, cars 4.5 x 1.8 x 1.5 m, ...) fitted to the tracked boxes, from the 3.5 m lane width of the
markings through the road VP, and from the period of broken lane lines where the road's marking standard is given
(``geometry.lane_dashes_m``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from topview.camera.dashes import height_from_dashes
from topview.camera.lens import DivisionLens
from topview.camera.pinhole import PinholeCamera
from topview.camera.survey import GroundFrame
from topview.frame_edge import EDGE_PX, whole_boxes
from topview.vp.lines import ground_candidates
from topview.vp.types import SceneGeometry, is_far_vp

LANE_WIDTH_M = 3.5  # the default lane width; set per camera where the road's standard is known
#: the field of view a camera whose view fixes no focal length is taken to have. A view without a vertical VP or a
#: second VP is mostly road, i.e. zoomed in: the JamCam views whose zenith gives one are 17-31 deg wide at
#: 352 px (4 of the 12 real clips; Piccadilly Circus's fisheye 50-75 deg), BrnoCompSpeed's truth-fitted cameras
#: 26-57 deg (median 36 deg). Until 2026-12-25 it was 60 deg, at which all of BrnoCompSpeed's views resampled to
#: 352 px that take it are 1.07-2.2x short, and JamCam's four clips on it had their walkers slow (0.81-1.08 m/s)
DEFAULT_HFOV_DEG = 45.0
MIN_HEIGHT_M, MAX_HEIGHT_M, DEFAULT_HEIGHT_M = 2.0, 30.0, 8.0
MAX_FIT_RMS = 0.15  # of the box height: a worse 3D box fit is a cut, hidden or mislabelled road user
MIN_SIZED_TRACKS = 3  # road users of a class whose spread measures their estimate's error
#: relative error of the camera height from one road user: people's heights and cars' sizes vary (adults
#: 1.7 +- 0.1 m; cars 4.0-5.0 m long), and a single box's fit adds its own. For one or two road users (a
#: still) this, divided by sqrt(n), is their estimate's error; their spread says too little.
ONE_ROAD_USER_ERROR = {"people": 0.10, "vehicles": 0.12}
#: relative error a size prior keeps however many road users agree: the class's mean size differs from the
#: prior's by about this much from place to place.
#: - vehicles: the fleet's mix. Under BrnoCompSpeed's truth-fitted cameras the stills' vehicles read the camera
#:   1.15x as high with the 4.5 x 1.8 x 1.5 m box, 1.04x with KITTI's mean car (Karlsruhe, 3.88 m long; check 3 of
#:   pipelines/evaluate_size_agreement.py). At 0.02, three Czech cars that
#:   agreed within 2% outvoted session2_left's lane markings: 14.7% distance error, against 2.4% at 0.08.
#: - people: adults' mean height differs between countries by a few percent (1.65-1.78 m). On the 12 synthetic
#:   scenes (true sizes) 0.03 beside 0.08 for vehicles keeps the median error within 40 m at 0.47 m; raising
#:   people's to 0.08 as well took it to 0.59 m (it let a class with a wider spread outweigh them).
#: - lanes: widths of 3.0-3.75 m.
#: - dashes: a standard's broken lines are painted to within a few percent. Under the truth-fitted calibration
#:   of BrnoCompSpeed they measure 9.1, 3.1 and 17.5-17.8 m for 9, 3 and 18 m patterns.
#:   Their measurement's own error (:func:`topview.camera.dashes.period_error`) is added to this in quadrature.
PRIOR_BIAS = {"people": 0.03, "vehicles": 0.08, "lanes": 0.07, "dashes": 0.02}
#: a lane width within this ratio of what the road users' sizes expect is theirs (see :func:`lane_period`): the
#: lane widths of one country differ by up to about a fifth (3.0-3.75 m), the fleets' sizes by about a tenth
LANES_NEAR_RATIO = 1.35
#: relative error (of the log) of the field-of-view prior's focal length: over fields of view spread evenly on
#: 20-75 deg the 45-deg prior's rms log error is 0.41 (the 60-deg prior's 0.52); over BrnoCompSpeed's 12 truth-fitted
#: cameras 0.31 (the 60-deg prior's 0.58, where it stated 0.3)
FOCAL_PRIOR_ERROR = 0.4
#: a road's grade (rise over run) that a focal length from the road VP and the vertical VP cannot see: it takes the
#: road's direction as horizontal, and a grade g moves its estimate by g / (2 cos(yaw) cos(tilt) sin(tilt)) in log,
#: i.e. ~4 g for a camera tilted 7 deg down, ~1.2 g at 30 deg. Most roads' grades are within 1-2% (UK motorways'
#: desirable maximum is 3%)
ROAD_GRADE = 0.01
#: a stated scale error (:func:`scale_rel_error`) this large is warned of in run.json and listed among the day
#: report's problems: the road users and lanes disagree, and at 25% a 2 m contact is 1.5-2.5 m
SCALE_ERROR_WARN = 0.25


@dataclass
class Calibration:
    """A metric camera. With a ``lens`` (a distorted view, :mod:`topview.camera.lens`) the camera lives on the
    undistorted canvas; :meth:`to_ground` and :meth:`to_image` still take and give the frame's own pixels."""

    camera: PinholeCamera
    mode: str
    confidence: float
    evidence: dict = field(default_factory=dict)
    lens: DivisionLens | None = None
    #: a surveyed camera's ground is the survey's frame, not the camera's BEV (:mod:`topview.camera.survey`)
    ground_frame: GroundFrame | None = None

    def to_ground(self, px) -> np.ndarray:
        """BEV metres (origin under the camera, +y along its view, +x right; a surveyed camera: the survey's
        frame) of frame pixels (N, 2)."""
        px = np.asarray(px, float).reshape(-1, 2)
        return self.canvas_to_ground(self.lens.to_canvas(px) if self.lens is not None else px)

    def canvas_to_ground(self, px) -> np.ndarray:
        """Ground metres of points on the camera's own (undistorted) image; the frame's pixels without a lens."""
        bev = self.camera.ground_from_image(px) - [self.camera.x_m, 0.0]
        return bev if self.ground_frame is None else self.ground_frame.from_bev(bev)

    def to_image(self, ground_m) -> np.ndarray:
        """Frame pixels of ground points (N, 2), in the frame :meth:`to_ground` gives."""
        g = np.asarray(ground_m, float).reshape(-1, 2)
        if self.ground_frame is not None:
            g = self.ground_frame.to_bev(g)
        px, _ = self.camera.project(np.column_stack([g[:, 0] + self.camera.x_m, g[:, 1], np.zeros(len(g))]))
        return self.lens.to_frame(px) if self.lens is not None else px

    def as_json(self) -> dict:
        c = self.camera
        return {"mode": self.mode, "focal_px": c.focal_px, "principal_point": c.K[:2, 2].tolist(),
                "lens": None if self.lens is None else self.lens.as_json(),
                "camera_height_m": c.height_m, "tilt_deg": c.tilt_deg, "roll_deg": c.roll_deg,
                "road_yaw_deg": self.evidence.get("road_yaw_deg"), "scale_source": self.evidence.get("scale_source"),
                "confidence": self.confidence,
                **({} if self.ground_frame is None else {"ground_frame": self.ground_frame.as_json()}),
                **{k: v for k, v in self.evidence.items() if k in ("vp", "vp2", "horizon", "focal_source", "lens_estimate",
                                                         "stability", "focal_fit", "focal_fit_ambiguous",
                                                         "zenith_refused", "survey", "map_pose",
                                                         "scale_rel_error", "focal_rel_error",
                                                         "along_road_rel_error", "across_road_rel_error")}}


def _angles(vp, horizon, f, width, height) -> tuple[float, float, float]:
    """Roll, tilt (deg) from the horizon and the road yaw (deg, road direction relative to the view)."""
    a, b, c = horizon
    cx, cy = width / 2, height / 2
    roll = -np.degrees(np.arctan2(-a, b))
    dist = (a * cx + b * cy + c) / np.hypot(a, b)  # signed: > 0 when the horizon is above the centre
    tilt = np.degrees(np.arctan2(dist, f))
    cam = PinholeCamera(width, height, f, 1.0, tilt, 0.0, roll)
    ray = cam.R.T @ np.linalg.inv(cam.K) @ np.array([vp[0], vp[1], 1.0])
    yaw = np.degrees(np.arctan2(ray[0], ray[1]))
    return float(roll), float(tilt), float(yaw)


def focal_from_vps(vp1, vp2, width, height) -> float | None:
    c = np.array([width / 2, height / 2])
    f2 = -float((np.asarray(vp1) - c) @ (np.asarray(vp2) - c))
    if f2 <= 0:
        return None
    f = float(np.sqrt(f2))
    return f if 0.3 * width < f < 5 * width else None


def pick_vp2(geometry: SceneGeometry, width: int, height: int):
    """Among the line VPs other than the road VP, the one giving the most ordinary focal length with it (the two
    must be orthogonal directions for f^2 = -(v1 - c).(v2 - c) to hold), or None.

    A VP more than ``FAR_VP_SIZES`` (:mod:`topview.vp.types`) image sizes from the centre is a direction, not a
    position: its lines are nearly parallel, so a small angular error moves it a long way, and f^2 grows with its
    distance (BrnoCompSpeed session3_right: a VP2 27 widths away gave f = 5041 px against 2738 px; its distance error
    55%; with the field-of-view prior instead, 24%)."""
    best = None
    vps = geometry.extra.get("vps") or []
    for v in (vps[i] for i in ground_candidates(geometry)):
        if np.allclose(v, geometry.vp) or is_far_vp(v, width, height):
            continue
        f = focal_from_vps(geometry.vp, v, width, height)
        if f is not None and (best is None or abs(np.log(f / width)) < abs(np.log(best[1] / width))):
            best = (v, f)
    return None if best is None else best[0]


def _zenith_fits_horizon(zenith, horizon, width, height, max_deg: float = 3.0) -> bool:
    """With square pixels and a centred principal point, the vertical VP lies on the line through the principal
    point perpendicular to the horizon; a "zenith" off that line is some other line family."""
    a, b, _ = horizon
    d = np.asarray(zenith, float) - [width / 2, height / 2]
    cos = abs(d @ [a, b]) / max(np.linalg.norm(d) * np.hypot(a, b), 1e-12)
    return bool(np.degrees(np.arccos(np.clip(cos, 0, 1))) <= max_deg)


def unit_camera(vp, horizon, width, height, focal_px: float | None = None, vp2=None,
                zenith=None) -> tuple[PinholeCamera, dict]:
    """The camera at height 1 m (scale still unknown). Focal length: given, else from the road VP and the
    vertical VP (poles, building edges; below the image for a camera looking down), else from a second
    horizontal VP, else a field-of-view prior."""
    source = "given"
    f = focal_px
    if f is None and zenith is not None and zenith[1] > height / 2 and _zenith_fits_horizon(zenith, horizon, width,
                                                                                           height):
        f = focal_from_vps(vp, zenith, width, height)
        source = "road VP and vertical VP" if f else source
    if f is None and vp2 is not None:
        f = focal_from_vps(vp, vp2, width, height)
        source = "two vanishing points" if f else source
    if f is None:
        f = width / 2 / np.tan(np.radians(DEFAULT_HFOV_DEG) / 2)
        source = f"{DEFAULT_HFOV_DEG:.0f} deg field-of-view prior"
    roll, tilt, yaw = _angles(vp, horizon, f, width, height)
    return PinholeCamera(width, height, float(f), 1.0, tilt, 0.0, roll), {"focal_source": source, "road_yaw_deg": yaw}


def lane_period(offsets: np.ndarray, tolerance: float = 0.15, near: float | None = None,
                max_ratio: float = LANES_NEAR_RATIO) -> tuple[float | None, int]:
    """The lane width (in the offsets' units) of painted lines across a road, and how many neighbour gaps it
    explains.

    Neighbouring markings are one lane apart, or two where a line is worn or hidden; the narrow gaps of hard
    shoulders, double lines and kerbs are not lanes. Each gap is tried as the width: it scores the gaps that are
    one (weight 1) or two (0.5) widths within ``tolerance`` and loses one for every other gap of half a width or
    more (no lane count fits it); narrower gaps are ignored. A width is refined as the mean of the gaps it
    explains, each divided by its lane count. The best score wins, then the widest; but where the other size
    evidence expects a width (``near``), the best of the widths within ``max_ratio`` of it that explain two gaps
    or more wins, whatever its score: the narrow gaps of shoulders, edge lines and the far carriageway's
    markings score a half lane above the lanes themselves (BrnoCompSpeed without its mask: session0_left and
    session2_left took 13.0 and 14.2 m from half lanes beside the vehicles' 8.5 and 9.4 m).
    """
    gaps = np.diff(np.sort(np.asarray(offsets, float)))
    gaps = gaps[gaps > 1e-9]
    if not len(gaps):
        return None, 0
    ratio = gaps[None, :] / gaps[:, None]  # (candidate width, gap)
    count = np.round(ratio)
    fits = (np.abs(ratio - count) < tolerance * count) & (count >= 1) & (count <= 2)
    misfit = ~fits & (ratio >= 0.5)
    score = (fits * np.where(count == 1, 1.0, 0.5)).sum(1) - misfit.sum(1)
    width = (gaps[None, :] / np.maximum(count, 1) * fits).sum(1) / np.maximum(fits.sum(1), 1)
    eligible = score > 0
    if near is not None:
        agrees = (np.abs(np.log(width / near)) <= np.log(max_ratio)) & (fits.sum(1) >= 2)
        eligible = agrees if agrees.any() else eligible
    if not eligible.any():
        return None, 0
    best = int(np.lexsort((-gaps, -score, ~eligible))[0])  # eligible, then the best score, then the widest
    return float(width[best]), int(fits[best].sum())


def unoccluded(tracks: pd.DataFrame, max_overlap: float = 0.05) -> np.ndarray:
    """Mask of the boxes that no nearer box (one reaching lower in the image, so standing in front on the
    ground) covers by more than ``max_overlap`` of their area. A queued car's box shows only what is not hidden,
    so it looks smaller, i.e. farther, and would inflate the camera height. One self-merge per frame."""
    t = tracks.reset_index(drop=True)
    if t.empty:
        return np.zeros(0, bool)
    a = t[["frame", "x1", "y1", "x2", "y2"]].reset_index(names="i")
    pairs = a.merge(a, on="frame", suffixes=("", "_o"))
    pairs = pairs[(pairs["i"] != pairs["i_o"]) & (pairs["y2_o"] > pairs["y2"])]
    iw = (np.minimum(pairs["x2"], pairs["x2_o"]) - np.maximum(pairs["x1"], pairs["x1_o"])).clip(lower=0)
    ih = (np.minimum(pairs["y2"], pairs["y2_o"]) - np.maximum(pairs["y1"], pairs["y1_o"])).clip(lower=0)
    area = ((pairs["x2"] - pairs["x1"]) * (pairs["y2"] - pairs["y1"])).clip(lower=1e-9)
    hidden = np.zeros(len(t), bool)
    hidden[pairs.loc[iw * ih > max_overlap * area, "i"].to_numpy()] = True
    return ~hidden


def track_headings(track_id: np.ndarray, xy: np.ndarray, default_rad: float, min_travel: float = 0.25,
                   max_curvature: float = 0.3) -> np.ndarray:
    """Heading (rad, 0 = +Y, toward +X) of each observation's track: the principal axis of the track's ground
    points; ``default_rad`` for tracks that travel less than ``min_travel`` (ground units; 0.25 of a unit-height
    camera is 2.5 m seen from 10 m) or wander more than ``max_curvature`` (minor / major axis). Vehicles crossing
    at a junction are boxed across the road, not along it."""
    from topview.vp.tracks import track_axes

    a = track_axes(track_id, xy[:, 0], xy[:, 1])
    moving = (a["n"] >= 5) & (a["travel"] >= min_travel) & (a["curvature"] <= max_curvature)
    heading = pd.Series(np.where(moving, np.pi / 2 - a["theta"], default_rad), index=a.index)
    return heading.reindex(track_id).to_numpy()


def heights_from_boxes(cam: PinholeCamera, tracks: pd.DataFrame, road_yaw_deg: float, border_px: float = EDGE_PX,
                       classes=("car", "bus", "truck"), sizes: dict | None = None) -> np.ndarray:
    """One camera height per track of ``classes``: in each whole, unhidden box a class-sized 3D box (a person is
    0.3 x 0.5 x 1.7 m) heading along its own track (along the road when it barely moves) is fitted with a free
    scale (see :mod:`topview.geometry.box3d`), and the track's median counts. Fitting a solid, rather than taking
    the box's bottom and top as foot and head, removes the ~6% bias of a body's depth; one vote per road user, so a
    bus in view for the whole clip does not outvote four cars seen briefly. ``sizes``: class sizes over the
    defaults (:func:`~topview.geometry.box3d.class_sizes`)."""
    from topview.geometry.box3d import SCALE_RANGE, class_sizes, fit_boxes

    v = tracks[tracks["class"].isin(classes) & unoccluded(tracks)]
    v = whole_boxes(v, cam.width, cam.height, border_px)  # a box cut by the frame edge shows part of a vehicle
    xy0 = cam.ground_from_image(np.column_stack([((v["x1"] + v["x2"]) / 2).to_numpy(), v["y2"].to_numpy()]))
    ok = np.isfinite(xy0).all(1)
    v, xy0 = v[ok], xy0[ok]
    if v.empty:
        return np.zeros(0)
    ids = v["track_id"].to_numpy() if "track_id" in v else np.arange(len(v))
    size = class_sizes(v["class"], sizes)
    heading = track_headings(ids, xy0, np.radians(road_yaw_deg))
    _, k, rms = fit_boxes(cam.P, v[["x1", "y1", "x2", "y2"]].to_numpy(), heading, size, xy0, fit_scale=True)
    good = rms < MAX_FIT_RMS * np.maximum((v["y2"] - v["y1"]).to_numpy(), 1)
    good &= (k > SCALE_RANGE[0] * 1.001) & (k < SCALE_RANGE[1] * 0.999)  # a fit held at its bound did not converge
    return pd.Series(1.0 / k[good]).groupby(ids[good]).median().to_numpy()


def median_and_error(values: np.ndarray) -> tuple[float, float]:
    """The median and its standard error (1.25 x the robust sigma / sqrt(n))."""
    med = float(np.median(values))
    sigma = 1.4826 * float(np.median(np.abs(values - med)))
    return med, 1.2533 * sigma / np.sqrt(len(values))


def combine_heights(estimates, errors) -> float:
    """Independent camera-height estimates, each weighted by its precision (1 / error^2): a class seen on many
    road users who agree outweighs one seen on a few who do not (e.g. a van among five "cars"). On the 12
    synthetic scenes of ``pipelines/evaluate_geometry.py`` this took the median position error within 40 m
    from 0.55 m (the median of the class estimates) to 0.44 m."""
    est, w = np.asarray(estimates, float), 1 / np.asarray(errors, float) ** 2
    return float((est * w).sum() / w.sum())


def scale_rel_error(estimates, errors, height_m: float) -> float:
    """The relative standard error of the combined camera height, and so of every distance it scales: the
    estimates' combined precision, widened by how much more they disagree than their errors allow (the Birge
    ratio, sqrt(chi^2 / (n - 1)), where it exceeds 1). It leaves out the focal length's share, which
    :func:`distance_rel_errors` adds by direction. On BrnoCompSpeed's 12 stills the scale that fits the truth
    lies within one, two and three such errors of ours on 7, 11 and 12 views (a normal error: 8, 11.4, 12), with
    the Czech broken lines on 9, 10 and 10 (2026-12-25); the scale that fits the pairs along the road lies within
    one, two and three along-road errors on 9, 12, 12, the one across it within the across-road errors on 9, 12,
    12 (``pipelines/evaluate_geometry.py --only brno``)."""
    est = np.asarray(estimates, float)
    rel = np.asarray(errors, float) / est
    se = 1 / np.sqrt((1 / rel ** 2).sum())
    if len(est) > 1:
        chi2 = (((np.log(est) - np.log(height_m)) / rel) ** 2).sum()
        se *= max(1.0, float(np.sqrt(chi2 / (len(est) - 1))))
    return float(se)


def focal_rel_error(focal_source: str, tilt_deg: float, road_yaw_deg: float, focal_ratio: float = 1.0) -> float:
    """The relative (log) standard error of the focal length, by where it came from: none when given (set by
    hand, saved), :data:`FOCAL_PRIOR_ERROR` for the field-of-view prior; from the road VP and the vertical VP, what
    an unseen road grade (:data:`ROAD_GRADE`) moves it by, combined with half the log spread of the focal lengths
    found on resampled copies of the view (``focal_ratio``, :mod:`topview.camera.stability`); from two horizontal
    VPs, that spread alone."""
    if "prior" in focal_source:
        return FOCAL_PRIOR_ERROR
    spread = np.log(max(focal_ratio, 1.0)) / 2
    if "vertical VP" in focal_source:
        tilt, yaw = np.radians(tilt_deg), np.radians(road_yaw_deg)
        grade = ROAD_GRADE / max(2 * abs(np.cos(yaw)) * np.cos(tilt) * abs(np.sin(tilt)), 1e-3)
        return float(np.hypot(grade, spread))
    if "two vanishing points" in focal_source:
        return float(spread)
    return 0.0


def distance_rel_errors(scale_rel_error: float | None, focal_rel_error: float | None,
                        along_road_share: float = 0.0) -> dict:
    """Relative standard errors of ground distances along and across the road. Lateral and vertical sizes (lane
    widths, vehicles' widths, people's heights) fix the scale across the road whatever the focal length, and along
    it distances then scale with the focal length (to first order): on BrnoCompSpeed's 12 views the scale that
    fits the truth along the road, over the one across it, follows the true over our focal length (correlation
    0.97 in log, median difference 3.4%). Broken lines (a length along the road) do the reverse:
    ``along_road_share`` is their weight in the camera height. None where the scale or the focal length states
    no error."""
    along, across = (direction_rel_error(scale_rel_error, focal_rel_error, a, along_road_share)
                     for a in (0.0, np.pi / 2))
    return {"along_road_rel_error": None if np.isnan(along) else float(along),
            "across_road_rel_error": None if np.isnan(across) else float(across)}


def direction_rel_error(scale_rel_error: float | None, focal_rel_error: float | None, angle_from_road_rad,
                        along_road_share: float = 0.0):
    """Relative standard error of a ground length (a distance, a speed) at ``angle_from_road_rad`` to the road:
    to first order its log moves with the scale and with the focal length's share of its own direction,
    cos^2 along the road and sin^2 across it (see :func:`distance_rel_errors`); NaN where either states none.
    Vectorised over the angles."""
    angle = np.asarray(angle_from_road_rad, float)
    if scale_rel_error is None or focal_rel_error is None:
        return np.full(angle.shape, np.nan) if angle.ndim else np.nan
    share = float(np.clip(along_road_share, 0, 1))
    c2 = np.cos(angle) ** 2
    return np.hypot(scale_rel_error, focal_rel_error * ((1 - share) * c2 + share * (1 - c2)))


def state_distance_errors(cal: "Calibration", focal_ratio: float = 1.0) -> None:
    """Write the focal length's and the distances' stated errors (:func:`focal_rel_error`, or a
    :mod:`topview.camera.focal_fit` refinement's own, and :func:`distance_rel_errors`) into ``cal.evidence``; again
    with the focal ratio once the view's stability is known."""
    ev = cal.evidence
    if ev.get("focal_fit"):  # refined by the broken lines against the other sizes: the fit states its own
        ev["focal_rel_error"] = float(ev["focal_fit"]["rel_error"])
    else:
        ev["focal_rel_error"] = focal_rel_error(ev["focal_source"], cal.camera.tilt_deg,
                                                ev.get("road_yaw_deg") or 0.0, focal_ratio)
    ev.update(distance_rel_errors(ev.get("scale_rel_error"), ev["focal_rel_error"],
                                  ev.get("along_road_share", 0.0)))


def scale_warnings(evidence: dict) -> list[str]:
    """What an automatic metric scale gives cause to doubt, for ``run.json`` and ``topview camera``: size
    evidence that disagrees (``scale_rel_error`` of :data:`SCALE_ERROR_WARN` or more), and a still's scale from
    its lane markings alone whose gaps one lane width explains only in part, which nothing else checks
    (BrnoCompSpeed session1_right without its mask: 3 of 6 gaps, a half lane read as a lane, 46.6% distance
    error under a stated 7%)."""
    warnings = []
    error = evidence.get("scale_rel_error")
    if error is not None and error >= SCALE_ERROR_WARN:
        warnings.append(f"the size evidence disagrees ({evidence.get('scale_source')}): a {error:.0%} error on the "
                        "camera's scale (calibration.json's scale_rel_error), and so on its distances and 2 m "
                        "contacts; pooling more of the camera's clips or stills (topview camera CLIP --pool ... "
                        "--save) narrows it where its road users were few, four or more surveyed points fix it")
    lanes = evidence.get("lane_gaps")
    if lanes and len(evidence.get("height_estimates_m") or []) == 1 and lanes["explained"] < lanes["gaps"]:
        warnings.append(f"the scale rests on the lane markings alone, and one lane width explains {lanes['explained']}"
                        f" of the {lanes['gaps']} gaps between them: a kerb, a barrier, a worn line or the far "
                        "carriageway's markings can turn it into a half or a double lane, and every distance with "
                        "it; check one known distance (topview camera --to-ground), give the road's lane width "
                        "(calibration.lane_width_m, --lane-width) or broken-line standards (geometry.lane_dashes_m, "
                        "--lane-dashes), or its country's (geometry.road_standards, --road-standards), or calibrate "
                        "from a clip with traffic")
    return warnings


def calibrate_metric(vp, horizon, width: int, height: int, tracks: pd.DataFrame | None = None, vp2=None,
                     focal_px: float | None = None, lane_offsets_unit: np.ndarray | None = None,
                     zenith=None, lane_width_m: float | None = None,
                     class_sizes: dict | None = None, dashed_lines: list | None = None,
                     dash_patterns: list[tuple[float, float]] | None = None) -> Calibration:
    """A metric camera with no manual input; ``confidence`` reflects how much size evidence agreed.
    ``lane_width_m``: the road's lane width where its standard is known (default :data:`LANE_WIDTH_M`);
    ``class_sizes``: the local fleet's (length, width, height) per class over the defaults; ``dashed_lines``
    (:func:`~topview.camera.dashes.dashed_lines` on the unit camera) and ``dash_patterns``: the broken lines in
    view and the road's standard patterns of them ((line, gap) m), a length along the road."""
    cam1, ev = unit_camera(vp, horizon, width, height, focal_px, vp2, zenith)
    estimates, errors, sources = [], [], []  # camera heights (m) and their standard errors
    if tracks is not None and len(tracks):
        for name, classes, noun in (("pedestrian height", ("person",), "people"),
                                    ("vehicle sizes", ("car", "bus", "truck"), "vehicles")):
            votes = heights_from_boxes(cam1, tracks, ev["road_yaw_deg"], classes=classes, sizes=class_sizes)
            votes = votes[(votes >= MIN_HEIGHT_M) & (votes <= MAX_HEIGHT_M)]
            if not len(votes):
                continue
            est, se = median_and_error(votes)
            if len(votes) < MIN_SIZED_TRACKS:  # too few to measure their spread
                se = ONE_ROAD_USER_ERROR[noun] * est / np.sqrt(len(votes))
            estimates.append(est)
            errors.append(max(se, PRIOR_BIAS[noun] * est))
            sources.append(f"{name} ({len(votes)} {noun}: {est:.2f} +- {errors[-1]:.2f} m)")
    if lane_offsets_unit is not None and len(lane_offsets_unit) >= 2:
        lane_m = lane_width_m or LANE_WIDTH_M
        near = lane_m / combine_heights(estimates, errors) if estimates else None  # the road users' lane width
        period, explained = lane_period(lane_offsets_unit, near=near)
        if period and near is not None and explained < 2 and abs(np.log(period / near)) > np.log(LANES_NEAR_RATIO):
            # one gap between two markings, no repeat, against the road users' sizes: it may be a lane, two, a
            # shoulder (BrnoCompSpeed session3_left at 352 px: 4.6 m against its vehicles' 10.5 m, 53.7% distance
            # error; 12.3% without it)
            sources.append(f"lane width {lane_m:g} m not taken (it explains {explained} of the "
                           f"{len(lane_offsets_unit) - 1} gaps, for a camera {lane_m / period:.2f} m up against "
                           f"the road users' {lane_m / near:.2f} m)")
            period = None
        lane_h = lane_m / period if period else None
        if lane_h is not None and MIN_HEIGHT_M <= lane_h <= MAX_HEIGHT_M:
            estimates.append(lane_h)
            errors.append(PRIOR_BIAS["lanes"] * lane_h)
            sources.append(f"lane width {lane_m:g} m ({explained} of {len(lane_offsets_unit) - 1} gaps: "
                           f"{lane_h:.2f} +- {errors[-1]:.2f} m)")
            ev["lane_gaps"] = {"explained": int(explained), "gaps": int(len(lane_offsets_unit) - 1)}
    dash_at = None  # which estimate, if any, is a length along the road
    if dashed_lines and dash_patterns:
        found = height_from_dashes(dashed_lines, dash_patterns,
                                   combine_heights(estimates, errors) if estimates else None)
        if found is not None and MIN_HEIGHT_M <= found[0] <= MAX_HEIGHT_M:
            dash_h, (line_m, gap_m), n, measured = found
            dash_at = len(estimates)
            estimates.append(dash_h)
            # the standard's own tolerance and the dashes' measurement, which grows as they shrink in the image
            errors.append(np.hypot(PRIOR_BIAS["dashes"], measured) * dash_h)
            sources.append(f"lane dashes {line_m:g} + {gap_m:g} m ({n} broken lines: {dash_h:.2f} +- "
                           f"{errors[-1]:.2f} m)")
    if estimates:
        h = combine_heights(estimates, errors)
        spread = float(np.std(estimates) / h) if len(estimates) > 1 else 0.15
        confidence = float(np.clip(1 - spread, 0.1, 1) * (0.6 if "prior" in ev["focal_source"] else 0.9))
        ev["scale_rel_error"] = scale_rel_error(estimates, errors, h)
        precision = 1 / np.asarray(errors, float) ** 2
        ev["along_road_share"] = 0.0 if dash_at is None else float(precision[dash_at] / precision.sum())
    else:
        h, confidence = DEFAULT_HEIGHT_M, 0.05
        ev["scale_rel_error"] = None  # a default height: the scale is a guess
        sources.append(f"no plausible size evidence: {DEFAULT_HEIGHT_M:.0f} m default height")
    cam = PinholeCamera(width, height, cam1.focal_px, h, cam1.tilt_deg, 0.0, cam1.roll_deg)
    ev.update({"scale_source": "; ".join(sources), "height_estimates_m": [float(e) for e in estimates],
               "height_errors_m": [float(e) for e in errors],
               "vp": [float(v) for v in vp], "horizon": [float(v) for v in horizon],
               "vp2": None if vp2 is None else [float(v) for v in vp2]})
    cal = Calibration(cam, "metric", confidence, ev)
    state_distance_errors(cal)
    return cal
