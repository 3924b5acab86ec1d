"""Broken lane lines as a metric scale: the period of their dashes along the road, in unit-camera units.

A road's broken lines follow its country's marking standard (on continental European motorways a 6 m line and a
12 m gap, elsewhere 3 m + 6 m), so one period of dashes is a known length *along* the road, where the lane width
and a car's width measure across it. Along one painted line the ground's image is an affine map of the line once
the horizon is right, whatever the focal length, so the dashes' period and duty cycle (line / period) are
measured on the unit-height camera and the duty cycle tells the patterns apart.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Sequence

import cv2
import numpy as np
import pandas as pd
from scipy.ndimage import maximum_filter1d, median_filter

from topview.camera.pinhole import PinholeCamera
from topview.vp.lines import angular_residual, detect_segments

DashPatterns = list[tuple[float, float]]  # a road's broken-line standards: (line, gap) in metres

MIN_SEGMENT_PX = 8.0  # a far dash's edge is short; LSD's own noise floor is below this
THROUGH_VP_DEG = 1.0
STEP_UNIT = 0.004  # profile step along the line (unit-height camera: 4 cm seen from 10 m)
MARKING_HALF_WIDTH_UNIT = 0.015  # a painted line is 0.125-0.25 m wide: its middle +- this is on the paint
BACKGROUND_UNIT = 0.06  # the road beside the line, either side
MIN_CONTRAST = 15.0  # grey levels above the road for a sample to be paint
DUTY_TOLERANCE = 0.08  # a dash's measured duty cycle is off the standard's by blur and wear
PERIOD_AGREEMENT = 0.15  # start-to-start and end-to-end periods agree this well for a clean pair of dashes
SMOOTH_UNIT = 0.04  # the median's length along the line (40 cm seen from 10 m): far shorter than any dash (1.5 m)
LOCAL_UNIT = 0.5  # how far either side the threshold's reference paint is (5 m from 10 m): about one dash period
LINES_AGREE = 0.05  # two broken lines agree on the camera height this well (their periods scatter by 2-6%)
CONSENSUS_RATIO = 2.0  # agreeing lines outvote other size evidence this far off (a lane count off: 2x)
OWN_FIT_MAX_DEG = 1.5  # a painted line's own fit this far off the road direction is another line (or none)
MAX_GAP_SHARE = 0.7  # a gap under this share of its dashes' mean contrast is bare road (broken_line_in_profile)
MIN_FILL = 0.5  # share of the periods in view that clean pairs of dashes must fill
#: clean pairs a line found only under another camera needs: each search more makes a chance pair likelier
#: (BrnoCompSpeed session3_right: a stray pair under 0.7x its focal length outvoted its centre line's two)
MIN_PAIRS_ELSEWHERE = 2
SAME_LINE_UNIT = 0.1  # lines found under two cameras this close (1 m seen from 10 m) are one: lanes are 3 m apart
#: how far a dash's start is found along its line, in pixels: the pairs' periods on BrnoCompSpeed's lines of
#: three pairs or more scatter as 0.4 px would at 1080p (5 lines) and as 1.05 px would resampled to 352 px (6)
START_ERROR_PX = 0.7


@dataclass(frozen=True)
class DashedLine:
    """One broken painted line along the road on the unit-height camera: its lateral offset, the median
    period and duty cycle of its clean dash pairs, and how many pairs; ``pair_px``: where each clean pair's two
    dash starts are in the image (canvas pixels, (pairs, 2, 2)), so the same dashes can be measured under
    another camera (:func:`under_camera`)."""
    offset: float
    period: float
    duty: float
    pairs: int
    pair_px: np.ndarray | None = field(default=None, compare=False, repr=False)
    #: the relative standard error of ``period`` as measured (:func:`period_error`); 0 where unknown
    period_error: float = 0.0


def under_camera(line: DashedLine, unit_cam: PinholeCamera) -> DashedLine:
    """The same dashes measured on another unit-height camera (another focal length, say): each clean pair's
    period is the ground distance between its two dash starts under that camera. The duty cycle stays: along one
    line the ground is an affine image of the line, whatever the focal length (once the horizon is right)."""
    if line.pair_px is None or not len(line.pair_px):
        return line
    ground = unit_cam.ground_from_image(line.pair_px.reshape(-1, 2)).reshape(-1, 2, 2)
    period = np.hypot(*(ground[:, 1] - ground[:, 0]).T)
    ok = np.isfinite(period) & (period > 0)
    if not ok.any():
        return line
    return DashedLine(line.offset, float(np.median(period[ok])), line.duty, line.pairs, line.pair_px,
                      period_error(line.pair_px[ok], unit_cam))


def period_error(pair_px: np.ndarray, unit_cam: PinholeCamera) -> float:
    """The relative standard error of the median period of a line's clean pairs (their dash starts in canvas
    pixels, (pairs, 2, 2)) under ``unit_cam``: each pair's period errs by its two starts' :data:`START_ERROR_PX`
    in ground metres there (a pixel of a far dash is far more ground than a near one's), the pairs together
    as their precisions add, or by how much the pairs' periods scatter where that is more (three pairs or
    more), and a median by sqrt(pi / 2) times a mean's. On BrnoCompSpeed resampled to JamCam's 352 px a
    6 + 12 m line's one pair errs by 1.0-2.0% per pixel, a 1.5 + 1.5 m line's by 11% in the median; at 1080p
    0.2-0.4% and 2-5%."""
    if pair_px is None or not len(pair_px):
        return 0.0
    starts = pair_px.reshape(-1, 2)
    ahead = pair_px[:, 1] - pair_px[:, 0]
    ahead = np.repeat(ahead / np.maximum(np.linalg.norm(ahead, axis=1, keepdims=True), 1e-9), 2, axis=0)
    ground = unit_cam.ground_from_image(starts)
    per_px = np.linalg.norm(unit_cam.ground_from_image(starts + ahead) - ground, axis=1).reshape(-1, 2)
    ground = ground.reshape(-1, 2, 2)
    period = np.linalg.norm(ground[:, 1] - ground[:, 0], axis=1)
    ok = np.isfinite(period) & (period > 0) & np.isfinite(per_px).all(1)
    if not ok.any():
        return 0.0
    period, per_px = period[ok], per_px[ok]
    each = START_ERROR_PX * np.hypot(*per_px.T) / period  # each pair's period's relative error
    error = 1 / np.sqrt((1 / each ** 2).sum())  # the near pairs', which are measured best, weigh most
    if len(period) >= 3:
        error = max(error, 1.4826 * float(np.median(np.abs(period / np.median(period) - 1))) / np.sqrt(len(period)))
    return float(np.sqrt(np.pi / 2) * error)  # a median's error is sqrt(pi / 2) times the mean's


def marking_lines(image_bgr: np.ndarray, unit_cam: PinholeCamera, vp, road_yaw_deg: float,
                  mask: np.ndarray | None = None, lens=None,
                  segments: np.ndarray | None = None) -> list[tuple[float, float, float]]:
    """Each painted line through the road VP as (offset on the road's axis, its own yaw in degrees, its offset
    on its own axis), on the unit-height camera, from LSD segments as short as a far dash (the lane-width scale
    keeps only long ones); the two edges of a line merge into one.

    A line's own yaw is a straight fit to its segments: a profile sampled on the road VP's ray drifts off a thin
    line wherever the VP, the road's curve or the lens bends it away (BrnoCompSpeed session3: the centre line's
    dashes near the bottom are 1.4-1.6 deg off the road VP's rays, a whole line width off the profile).
    ``segments``: :func:`marking_segments` of this image, where they were found already (under another camera)."""
    seg = marking_segments(image_bgr, mask, lens) if segments is None else segments
    if not len(seg):
        return []
    seg = seg[angular_residual(seg, np.array([[vp[0], vp[1], 1.0]]))[0] < np.radians(THROUGH_VP_DEG)]
    ground = unit_cam.ground_from_image((seg[:, :2] + seg[:, 2:]) / 2)
    keep = np.isfinite(ground).all(1)
    seg, ground = seg[keep], ground[keep]
    yaw = np.radians(road_yaw_deg)
    offsets = ground @ np.array([np.cos(yaw), -np.sin(yaw)])
    order = np.argsort(offsets)
    groups = np.split(order, np.flatnonzero(np.diff(offsets[order]) > 2 * MARKING_HALF_WIDTH_UNIT) + 1)
    lines = []
    for g in (g for g in groups if len(g) >= 2):
        offset = float(offsets[g].mean())
        lines.append((offset, *_own_axis(unit_cam, seg[g], road_yaw_deg, offset)))
    return lines


def marking_segments(image_bgr: np.ndarray, mask: np.ndarray | None = None, lens=None) -> np.ndarray:
    """The LSD segments painted lines are looked for among, as short as a far dash's edge; camera-free, so found
    once for every camera a still is searched under."""
    return detect_segments(image_bgr, mask, lens=lens, min_length_px=MIN_SEGMENT_PX)


def _own_axis(unit_cam: PinholeCamera, seg: np.ndarray, road_yaw_deg: float, offset: float) -> tuple[float, float]:
    """(yaw deg, offset) on the ground of the straight image line that fits ``seg`` best (total least squares on
    the endpoints, weighted by length); the road's own when the fit is degenerate or turns more than
    :data:`OWN_FIT_MAX_DEG`."""
    ends = seg.reshape(-1, 2)
    weight = np.repeat(np.hypot(*(seg[:, 2:] - seg[:, :2]).T), 2)
    centre = np.average(ends, axis=0, weights=weight)
    d = ends - centre
    cov = (d * weight[:, None]).T @ d
    normal = np.linalg.eigh(cov)[1][:, 0]  # the smallest spread's direction
    image_line = np.array([normal[0], normal[1], -normal @ centre])
    a, b, c = unit_cam.image_from_ground().T @ image_line  # the same line on the ground: a X + b Y + c = 0
    if not np.isfinite([a, b, c]).all() or np.hypot(a, b) < 1e-12:
        return road_yaw_deg, offset
    # the ground line's direction (sin yaw, cos yaw) is perpendicular to (a, b); keep the one pointing ahead
    own = np.arctan2(b, -a)
    yaw = np.radians(road_yaw_deg)
    if np.cos(own - yaw) < 0:
        own += np.pi
    if abs(np.degrees(np.angle(np.exp(1j * (own - yaw))))) > OWN_FIT_MAX_DEG:
        return road_yaw_deg, offset
    own_offset = -c / np.hypot(a, b) * np.sign(a * np.cos(own) - b * np.sin(own))
    return float(np.degrees(own)), float(own_offset)


def _axes(yaw_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """Unit vectors across and along a ground axis at ``yaw_deg`` (the BEV's +x right, +y ahead)."""
    yaw = np.radians(yaw_deg)
    return np.array([np.cos(yaw), -np.sin(yaw)]), np.array([np.sin(yaw), np.cos(yaw)])


def _profile(gray: np.ndarray, valid: np.ndarray, unit_cam: PinholeCamera, road_yaw_deg: float, offset: float,
             along: np.ndarray, lens=None) -> np.ndarray:
    """Contrast of the paint over the road (grey levels; NaN off the frame or the mask) at ``along`` on the
    line at ``offset``: the brightest of three samples across the line, less the darker side of the road."""
    across, ahead = _axes(road_yaw_deg)
    h, w = gray.shape

    def sample(d: float) -> tuple[np.ndarray, np.ndarray]:
        xy = (offset + d) * across + along[:, None] * ahead
        px, depth = unit_cam.project(np.column_stack([xy, np.zeros(len(xy))]))
        if lens is not None:
            px = lens.to_frame(px)
        ok = (depth > 0) & np.isfinite(px).all(1)
        ok &= (px[:, 0] >= 0) & (px[:, 0] <= w - 1) & (px[:, 1] >= 0) & (px[:, 1] <= h - 1)
        px = np.where(ok[:, None], px, 0).astype(np.float32)
        v = cv2.remap(gray, px[:, 0].reshape(1, -1), px[:, 1].reshape(1, -1), cv2.INTER_LINEAR).ravel()
        ok &= valid[px[:, 1].astype(int), px[:, 0].astype(int)]
        return v, ok

    paint = [sample(d) for d in (-MARKING_HALF_WIDTH_UNIT, 0.0, MARKING_HALF_WIDTH_UNIT)]
    road = [sample(d) for d in (-BACKGROUND_UNIT, BACKGROUND_UNIT)]
    ok = np.logical_and.reduce([o for _, o in paint + road])
    contrast = np.max([v for v, _ in paint], 0) - np.min([v for v, _ in road], 0)
    return np.where(ok, contrast, np.nan)


def dashes_in_profile(along: np.ndarray, contrast: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(start, end) along the line of the whole dashes in a contrast profile: runs of paint, fully inside the
    valid part of the profile, at least half as long as the longest (bits of wear and stains are shorter)."""
    valid = np.isfinite(contrast)
    if valid.sum() < 20:
        return np.zeros(0), np.zeros(0)
    step = float(np.median(np.diff(along))) if len(along) > 1 else 1.0
    # a far dash is thinner and more blurred than a near one: its paint stands out less, and a stain or a worn
    # patch splits it. So: a short median, and half the brightest paint *near each sample* as the threshold
    # (BrnoCompSpeed session3: the far dashes' contrast is half the near ones', under half the line's 95th pct)
    smooth = median_filter(np.nan_to_num(contrast, nan=-np.inf), size=max(1, int(round(SMOOTH_UNIT / step))) | 1)
    smooth = np.where(valid, smooth, 0.0)
    near_paint = maximum_filter1d(smooth, size=max(1, int(round(2 * LOCAL_UNIT / step))) | 1)
    threshold = np.maximum(MIN_CONTRAST, 0.5 * near_paint)
    paint = (valid & (smooth > threshold)).astype(np.int8)
    edge = np.diff(np.concatenate([[0], paint, [0]]))
    start, end = np.flatnonzero(edge == 1), np.flatnonzero(edge == -1) - 1
    # a run touching the profile's end or an invalid sample may be cut: not whole
    before = np.concatenate([[False], valid])[start]
    after = np.concatenate([valid, [False]])[end + 1]
    whole = before & after
    start, end = along[start[whole]], along[end[whole]]
    length = end - start
    keep = length >= 0.5 * length.max() if len(length) else np.zeros(0, bool)
    return start[keep], end[keep]


def dashed_lines(image_bgr: np.ndarray, unit_cam: PinholeCamera, vp, road_yaw_deg: float,
                 duties: list[float], mask: np.ndarray | None = None, lens=None,
                 max_range: float = 12.0, also_under: Sequence[tuple[PinholeCamera, float]] = (),
                 segments: np.ndarray | None = None) -> list[DashedLine]:
    """The broken lines through the road VP whose clean dash pairs have one of ``duties`` (line / period)
    within :data:`DUTY_TOLERANCE`, nearest first. ``max_range``: how far along the road to look (unit-height
    camera: 12 = 120 m seen from 10 m).

    ``also_under``: more unit-height cameras (with their road yaw) to look under, say at other focal lengths,
    each line found there measured under ``unit_cam`` (:func:`under_camera`); of a line found under several
    the reading with the most clean pairs is kept, and a line found only elsewhere needs
    :data:`MIN_PAIRS_ELSEWHERE`. The search's steps, widths and range are ground lengths on the camera it runs
    under, so where the focal length is off a thin or far line can slip between them (BrnoCompSpeed
    session3_right's centre line is found under 1663 px and missed under 2000-2738 px)."""
    segments = marking_segments(image_bgr, mask, lens) if segments is None else segments
    gray = image_bgr if image_bgr.ndim == 2 else cv2.cvtColor(image_bgr, cv2.COLOR_BGR2GRAY)
    gray = gray.astype(np.float32)
    valid = np.ones(gray.shape, bool) if mask is None else mask > 0
    along = np.arange(0.0, max_range, STEP_UNIT)

    def under(cam: PinholeCamera, yaw: float) -> list[DashedLine]:
        return _dashed_lines(image_bgr, gray, valid, along, cam, vp, yaw, duties, mask, lens, segments)

    found = under(unit_cam, road_yaw_deg)
    for cam, yaw in also_under:
        for line in under(cam, yaw):
            line = under_camera(line, unit_cam)
            offset = _offset_under(line, unit_cam, road_yaw_deg)
            same = [i for i, d in enumerate(found) if abs(d.offset - offset) <= SAME_LINE_UNIT]
            if not same:
                if line.pairs >= MIN_PAIRS_ELSEWHERE:
                    found.append(replace(line, offset=offset))
            elif line.pairs > found[same[0]].pairs:
                found[same[0]] = replace(line, offset=found[same[0]].offset)
    return sorted(found, key=lambda d: abs(d.offset))


def _offset_under(line: DashedLine, unit_cam: PinholeCamera, road_yaw_deg: float) -> float:
    """A line's offset on the road's axis under ``unit_cam``: the median of its dash starts'."""
    ground = unit_cam.ground_from_image(line.pair_px.reshape(-1, 2))
    return float(np.nanmedian(ground @ _axes(road_yaw_deg)[0]))


def _dashed_lines(image_bgr, gray, valid, along, unit_cam, vp, road_yaw_deg, duties, mask, lens,
                  segments) -> list[DashedLine]:
    """:func:`dashed_lines` under one camera, from the marking ``segments`` (``gray``: the image as float grey,
    ``valid``: its pixels that count, ``along``: the profile's steps)."""
    found = []
    for offset, own_yaw, own_offset in marking_lines(image_bgr, unit_cam, vp, road_yaw_deg, mask=mask, lens=lens,
                                                     segments=segments):
        # the profile on the road VP's ray and on the line's own straight fit: whichever follows the paint
        # better (more clean pairs; the ray on a tie). On BrnoCompSpeed session3_right only the fit finds the
        # centre line's dashes, on session3_left only the ray does (its fit leans on the far, lens-bent dashes)
        tries = [_dashed_line(gray, valid, unit_cam, yaw, off, along, duties, lens)
                 for yaw, off in ((road_yaw_deg, offset), (own_yaw, own_offset))]
        tries = [t for t in tries if t is not None]
        if tries:
            best = max(tries, key=lambda t: t[2])
            found.append(DashedLine(float(offset), *best))
    return found


def _dashed_line(gray: np.ndarray, valid: np.ndarray, unit_cam: PinholeCamera, yaw_deg: float, offset: float,
                 along: np.ndarray, duties: list[float], lens) -> tuple[float, float, int, np.ndarray, float] | None:
    """(period, duty, clean pairs, the pairs' dash starts in canvas pixels, the period's relative error) of the
    dashes on the ground line at ``offset`` on the axis ``yaw_deg``, or None when it is not a broken line of one
    of ``duties``."""
    found = broken_line_in_profile(along, _profile(gray, valid, unit_cam, yaw_deg, offset, along, lens), duties)
    if found is None:
        return None
    period, duty, pairs, starts = found
    across, ahead = _axes(yaw_deg)
    ground = offset * across + starts.reshape(-1, 1) * ahead
    px, _ = unit_cam.project(np.column_stack([ground, np.zeros(len(ground))]))
    px = px.reshape(-1, 2, 2)
    return period, duty, pairs, px, period_error(px, unit_cam)


def broken_line_in_profile(along: np.ndarray, contrast: np.ndarray,
                           duties: list[float]) -> tuple[float, float, int, np.ndarray] | None:
    """(period, duty, clean pairs, each clean pair's two dash starts along the line (pairs, 2)) of a contrast
    profile along a painted line when it is a broken line of one of ``duties``, else None. A clean pair:
    start-to-start and end-to-end periods agree, the duty cycle is a standard's, and the gap between is bare
    road."""
    start, end = dashes_in_profile(along, contrast)
    if len(start) < 2:
        return None
    seen = along[np.isfinite(contrast)]
    span = seen.max() - seen.min()
    period, period_end = np.diff(start), np.diff(end)
    duty = (end - start)[:-1] / period
    clean = np.abs(period - period_end) <= PERIOD_AGREEMENT * period
    clean &= np.min(np.abs(duty[:, None] - np.asarray(duties)[None]), 1) <= DUTY_TOLERANCE
    # the gap between two dashes is bare road. A solid line's shaded or worn stretches split it into runs too, but
    # between the runs kept as dashes lie shorter runs of paint: the "gap" is still mostly paint (BrnoCompSpeed
    # session3_right without its mask: its edge line read as 6 + 12 m, gaps at 0.83 of its dashes' contrast;
    # session 3's worn, faint dashes have gaps at 0.35-0.56 of theirs, sessions 0-2's at 0.03-0.31)
    dash_contrast, gap_contrast = _mean_contrast(along, contrast, start, end)
    clean &= gap_contrast < MAX_GAP_SHARE * np.minimum(dash_contrast[:-1], dash_contrast[1:])
    # a broken line is broken all along: its clean pairs fill at least half of the periods in view (a few
    # stains or road studs that happen to fit one pair do not)
    if not clean.any() or clean.sum() < MIN_FILL * (span / np.median(period[clean]) - 1):
        return None
    pair_starts = np.column_stack([start[:-1], start[1:]])[clean]
    return float(np.median(period[clean])), float(np.median(duty[clean])), int(clean.sum()), pair_starts


def _mean_contrast(along: np.ndarray, contrast: np.ndarray, start: np.ndarray, end: np.ndarray):
    """Mean contrast over the valid samples of each dash [start, end] and of each gap between two (vectorised
    with cumulative sums)."""
    ok = np.isfinite(contrast)
    total = np.concatenate([[0.0], np.cumsum(np.where(ok, contrast, 0.0))])
    count = np.concatenate([[0], np.cumsum(ok)])
    i0, i1 = np.searchsorted(along, start), np.searchsorted(along, end, side="right")

    def mean(a, b):
        return (total[b] - total[a]) / np.maximum(count[b] - count[a], 1)

    return mean(i0, i1), mean(i1[:-1], i0[1:])


def pattern_duties(patterns_m) -> list[float]:
    """The duty cycles (line / period) of standard (line, gap) patterns."""
    return [float(line / (line + gap)) for line, gap in patterns_m]


def height_from_dashes(lines: list[DashedLine], patterns_m, near_height_m: float | None,
                       max_ratio: float = 1.35) -> tuple[float, tuple[float, float], int, float] | None:
    """The camera height (m) that makes the dashes one of the standard ``patterns_m`` ((line, gap) in metres),
    its pattern, how many lines agree and the height's relative error as measured (the lines' ``period_error``
    combined as their pair-weighted mean's), or None.

    Patterns of one duty cycle (3 + 6 and 6 + 12 m) differ by their length alone. Where two or more lines agree
    on a height (within :data:`LINES_AGREE`) under some choice of their patterns, and the other size evidence, if
    any, is within :data:`CONSENSUS_RATIO` of it, that height wins: the lines of one road measure one camera
    (BrnoCompSpeed session0_left without its mask: a 1.5 + 1.5 m and a 3 + 6 m line agree on 8.1-8.2 m, where its
    lane width, 3 of 5 gaps, says 13 m). The more patterns a country has, the likelier two lines agree by chance
    (JamCam 07307 under the UK's six: 3.9 and 4.3 m, against 15.7 m from 20 vehicles), hence the bound. Otherwise
    each line takes the pattern nearest ``near_height_m``, none farther than ``max_ratio`` from it counting, and the
    line nearest it wins; without other evidence only a duty cycle that one pattern has decides."""
    if not lines or not patterns_m:
        return None
    patterns = np.asarray(patterns_m, float).reshape(-1, 2)
    period_m, duty_m = patterns.sum(1), patterns[:, 0] / patterns.sum(1)
    cands = pd.DataFrame([(i, k, period_m[k] / line.period, line.pairs, len(fits), line.period_error)
                          for i, line in enumerate(lines)
                          for fits in [np.flatnonzero(np.abs(duty_m - line.duty) <= DUTY_TOLERANCE)] for k in fits],
                         columns=["line", "pattern", "h", "pairs", "options", "error"])
    if cands.empty:
        return None
    log_h = np.log(cands["h"].to_numpy())
    close = np.abs(log_h[:, None] - log_h[None]) <= np.log(1 + LINES_AGREE)
    agreeing = np.array([cands["line"][row].nunique() for row in close])
    if near_height_m is not None:  # a consensus far from the other evidence is a chance one
        agreeing[np.abs(log_h - np.log(near_height_m)) > np.log(CONSENSUS_RATIO)] = 0
    if agreeing.max() >= 2:
        order = np.lexsort((-np.abs(log_h - np.log(near_height_m or np.exp(log_h.mean()))),  # then: nearest
                            np.array([cands["pairs"][row].sum() for row in close]), agreeing))
        best = close[order[-1]]
        picked = cands[best].assign(misfit=np.abs(log_h[best] - log_h[order[-1]]))
        rows = picked.sort_values("misfit").drop_duplicates("line")
    elif near_height_m is None:
        rows = cands[cands["options"] == 1]
    else:
        misfit = np.abs(log_h - np.log(near_height_m))
        rows = cands.assign(misfit=misfit).sort_values("misfit").drop_duplicates("line")
        rows = rows[rows["misfit"] <= np.log(max_ratio)]
        # lines that disagree cannot all be right: the one nearest the other evidence (BrnoCompSpeed
        # session2_left blurred by 0.5 px: a one-pair stray at 11.3 m beside its 6 + 12 m line at 7.9 m)
        rows = rows[np.abs(np.log(rows["h"] / rows["h"].iloc[0])) <= np.log(1 + LINES_AGREE)] if len(rows) else rows
    if rows.empty:
        return None
    h = float(np.average(rows["h"], weights=rows["pairs"]))
    weight = rows["pairs"].to_numpy(float) / rows["pairs"].sum()
    error = float(np.sqrt((weight ** 2 * rows["error"].to_numpy(float) ** 2).sum()))
    top = int(rows.groupby("pattern")["pairs"].sum().idxmax())
    return h, (float(patterns[top, 0]), float(patterns[top, 1])), len(rows), error
