"""The focal length refined where broken lines and the other sizes disagree on the camera height.

People's heights, lane widths and vehicles' widths are upright or across the road: they fix the camera height
whatever the focal length. A broken line's period is a length *along* the road, and the height it gives moves
with the focal length (about as its inverse, less where the road runs across the view). So where a view's broken
lines and its other sizes disagree, the focal length is off, and the one that makes them agree, weighed against
the focal length's own stated error (its prior), is a better one. It matters where the vertical VP is weak or
missing: BrnoCompSpeed session3_center's few vertical edges give a focal length 17% short of the truth-fitted
one, and its one person and its centre line's dashes then disagree.

Only with broken-line standards given (``geometry.lane_dashes_m``) and at least one other size; the calibration is
redone at each tried focal length, so its broken lines, lanes and road users' sizes are measured under that
camera.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from topview.camera.calibrate import Calibration, calibrate_metric, state_distance_errors, unit_camera
from topview.camera.dashes import DashedLine, dashed_lines, pattern_duties, under_camera
from topview.camera.lanes import lane_marking_offsets
from topview.camera.pinhole import PinholeCamera

#: focal lengths tried, as factors of the calibrated one: a coarse grid over 0.6-1.67x (BrnoCompSpeed's two views
#: on the 45-deg prior have truth-fitted focal lengths 0.76x and 1.18x of it, those on the vertical VP
#: 0.89-1.21x), then the two halfway points either side of the best
COARSE_FACTORS = np.exp(np.linspace(np.log(0.6), np.log(1 / 0.6), 7))
#: below this chi-square (one stated error) the broken lines agree with the other sizes: nothing to refine
AGREE_CHI2 = 1.0
#: two separate minima of the score this close (two stated errors) leave the focal length open: a country's
#: patterns of one duty cycle (3 + 6 and 6 + 12 m) read one line at two lengths, so two focal lengths about
#: 2.4x apart make it agree with the other sizes (a synthetic road of 6 + 12 m lines seen at 1800 px, from the
#: 1159 px prior: 824 px and 1932 px score 0.7 and 2.4)
AMBIGUOUS_CHI2 = 4.0
#: focal lengths, as factors of the calibrated one, the broken lines are also looked for under
#: (:func:`other_focal_cameras`), since the search's steps and widths are ground lengths on its camera
SEARCH_FACTORS = (0.7, 1.4)


@dataclass(frozen=True)
class FocalFit:
    """The refined focal length (factor of the calibrated one), its stated relative error, its calibration, and
    what was tried: (factor, chi-square of the sizes plus the prior, whether broken lines were found there)."""
    factor: float
    rel_error: float
    calibration: object
    tried: tuple[tuple[float, float, bool], ...]
    ambiguous: tuple[float, ...] = ()  # the factors of rival minima, where the fit left the focal length alone

    def as_json(self) -> dict:
        return {"factor": self.factor, "rel_error": self.rel_error,
                "tried": [{"factor": k, "score": c if np.isfinite(c) else None, "dashes": d} for k, c, d in self.tried]}


def size_chi2(evidence: dict) -> float:
    """How far the camera-height estimates of a calibration disagree, in their stated errors (chi-square about
    their weighted mean in log); NaN without broken lines among them or without another size beside them."""
    est = np.asarray(evidence.get("height_estimates_m") or [], float)
    err = np.asarray(evidence.get("height_errors_m") or [], float)
    if len(est) < 2 or not evidence.get("along_road_share"):
        return float("nan")
    log_h, w = np.log(est), (est / err) ** 2
    mean = (w * log_h).sum() / w.sum()
    return float((w * (log_h - mean) ** 2).sum())


def fit_focal(calibrate_at: Callable[[float], object], base, focal_rel_error: float) -> FocalFit | None:
    """The focal length at which ``calibrate_at(focal_px)`` (a metric calibration with the focal length given)
    has its sizes agree best, with the calibrated ``base`` one's ``focal_rel_error`` as a log-normal prior; None
    where the broken lines already agree with the other sizes (or either is missing); factor 1 with the rivals
    in ``ambiguous`` where two separate minima score within :data:`AMBIGUOUS_CHI2`.

    ``calibrate_at`` should measure the base calibration's own broken lines under each camera
    (:func:`topview.camera.dashes.under_camera`) rather than look for them again: a worn line found under one
    camera can be missed under the next, and the score would jump. Focal lengths at which a calibration has no
    broken lines do not count. The score is tried on a coarse grid, then halfway either side of its best, then
    at the vertex of a parabola through the best three; the parabola's curvature is the refined focal length's
    stated error (never above the prior's)."""
    f0 = float(base.camera.focal_px)
    chi0 = size_chi2(base.evidence)
    if not np.isfinite(chi0) or chi0 <= AGREE_CHI2 or not focal_rel_error:
        return None
    tried: dict[float, tuple[float, object]] = {}

    def score(k: float) -> float:
        if k not in tried:
            cal = base if k == 1.0 else calibrate_at(f0 * k)
            tried[k] = (size_chi2(cal.evidence) + (np.log(k) / focal_rel_error) ** 2, cal)
        return tried[k][0]

    factors = [1.0 if abs(np.log(k)) < 1e-9 else float(k) for k in COARSE_FACTORS]
    coarse = np.array([score(k) for k in factors])
    best = int(np.nanargmin(coarse))  # the base calibration's own score is finite
    vals = np.where(np.isfinite(coarse), coarse, np.inf)
    minima = np.flatnonzero(np.isfinite(vals) & (vals < np.r_[np.inf, vals[:-1]]) & (vals <= np.r_[vals[1:], np.inf]))
    rivals = minima[vals[minima] - vals[best] < AMBIGUOUS_CHI2]
    if len(rivals) > 1:
        return FocalFit(1.0, focal_rel_error, base, _tried(tried), tuple(float(factors[i]) for i in rivals))
    step = np.log(factors[1] / factors[0]) / 2
    for k in (factors[best] * np.exp(-step), factors[best] * np.exp(step)):
        score(float(k))

    def best_tried() -> tuple[np.ndarray, np.ndarray, int]:
        ks = np.array(sorted(tried))
        values = np.array([tried[k][0] for k in ks])
        return ks, values, int(np.nanargmin(values))

    rel = focal_rel_error
    ks, values, i = best_tried()
    if 0 < i < len(ks) - 1 and np.isfinite(values[i - 1:i + 2]).all():
        # a parabola through the best and its neighbours (in log): its vertex is the best focal length between
        # them, its curvature the score's width, i.e. the refined focal length's error
        x = np.log(ks[i - 1:i + 2])
        a, b, _ = np.polyfit(x, values[i - 1:i + 2], 2)
        if a > 0:
            rel = float(min(1 / np.sqrt(a), focal_rel_error))
            score(float(np.exp(np.clip(-b / (2 * a), x[0], x[2]))))
    ks, _, i = best_tried()
    return FocalFit(float(ks[i]), rel, tried[ks[i]][1], _tried(tried))


def _tried(tried: dict) -> tuple[tuple[float, float, bool], ...]:
    return tuple((float(k), float(tried[k][0]), bool(np.isfinite(tried[k][0]))) for k in sorted(tried))


REFINED_SOURCE = "broken lines against the other sizes"


def find_dashed_lines(frame_bgr: np.ndarray, unit_cam: PinholeCamera, road_yaw_deg: float, vp, horizon,
                      dash_patterns, mask: np.ndarray | None = None, lens=None) -> list[DashedLine]:
    """The view's broken lines of ``dash_patterns`` as the calibration measures them: looked for under its
    calibrated unit-height camera and under :func:`other_focal_cameras`, and measured under the calibrated one."""
    return dashed_lines(frame_bgr, unit_cam, vp, road_yaw_deg, pattern_duties(dash_patterns), mask=mask, lens=lens,
                        also_under=other_focal_cameras(vp, horizon, unit_cam.width, unit_cam.height,
                                                       unit_cam.focal_px))


def other_focal_cameras(vp, horizon, width: int, height: int, focal_px: float) -> list[tuple[PinholeCamera, float]]:
    """Unit-height cameras of this view at :data:`SEARCH_FACTORS` times ``focal_px``, with their road yaw: for
    :func:`topview.camera.dashes.dashed_lines`' ``also_under``, so that a broken line the calibrated camera's
    search misses, as it can where the focal length is off, is found under another."""
    cams = []
    for k in SEARCH_FACTORS:
        cam, ev = unit_camera(vp, horizon, width, height, focal_px=focal_px * k)
        cams.append((cam, float(ev["road_yaw_deg"])))
    return cams


def calibrator(frame_bgr: np.ndarray, vp, horizon, width: int, height: int, dashed: list[DashedLine],
               dash_patterns, tracks=None, lane_segments: np.ndarray | None = None, mask: np.ndarray | None = None,
               lens=None, **sizes) -> Callable[[float], Calibration]:
    """``calibrate_at(focal_px)`` for :func:`fit_focal`: the metric calibration of this view at a given focal
    length, its broken lines ``dashed`` (found once) measured under that camera, its lane markings read from
    ``lane_segments`` (a still's; None: no lane width, as on a clip) and its ``tracks``' road users sized under it.
    ``sizes``: :func:`~topview.camera.calibrate.calibrate_metric`'s ``lane_width_m`` and ``class_sizes``."""
    def calibrate_at(focal_px: float) -> Calibration:
        cam, ev = unit_camera(vp, horizon, width, height, focal_px=focal_px)
        lanes = None if lane_segments is None else lane_marking_offsets(
            frame_bgr, cam, vp, ev["road_yaw_deg"], mask=mask, lens=lens, segments=lane_segments)
        return calibrate_metric(vp, horizon, width, height, tracks=tracks, focal_px=focal_px, lane_offsets_unit=lanes,
                                dashed_lines=[under_camera(d, cam) for d in dashed], dash_patterns=dash_patterns,
                                **sizes)
    return calibrate_at


def refine_focal(cal, calibrate_at: Callable[[float], object]):
    """``cal`` (an automatic metric calibration with its errors stated) at the focal length :func:`fit_focal`
    finds, its evidence saying so (``focal_source`` :data:`REFINED_SOURCE`, ``focal_fit`` with the focal length
    it started from), or ``cal`` itself where the broken lines agree with the other sizes already, or where two
    focal lengths fit about as well (``focal_fit_ambiguous``: their factors)."""
    fit = fit_focal(calibrate_at, cal, cal.evidence.get("focal_rel_error") or 0.0)
    if fit is not None and fit.ambiguous:
        cal.evidence["focal_fit_ambiguous"] = list(fit.ambiguous)
    if fit is None or fit.factor == 1.0:
        return cal
    refined = fit.calibration
    ev = refined.evidence
    ev["focal_source"] = REFINED_SOURCE
    ev["focal_fit"] = {**fit.as_json(), "from_focal_px": float(cal.camera.focal_px),
                       "from_focal_source": cal.evidence["focal_source"]}
    if "stability" in cal.evidence:  # the vertical VP's, which the fit started from
        ev["stability"] = cal.evidence["stability"]
    state_distance_errors(refined)
    return refined


def focal_fit_warning(evidence: dict, focal_px: float) -> str | None:
    """The warning a calibration whose broken lines fit two focal lengths deserves (``focal_fit_ambiguous``), or
    None."""
    rivals = evidence.get("focal_fit_ambiguous")
    if not rivals:
        return None
    lengths = " and ".join(f"{focal_px * k:.0f} px" for k in rivals)
    return (f"the broken lines and the other sizes agree at two focal lengths, about {lengths} (patterns of one duty "
            f"cycle, such as 3 + 6 and 6 + 12 m, read a line at two lengths): the focal length stays "
            f"{focal_px:.0f} px ({evidence.get('focal_source')}), and its distances along the road are as uncertain "
            "as that; the camera's focal length in the manifest or four or more surveyed points settle it")
