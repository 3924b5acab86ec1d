"""Line-based VPs: LSD segments -> RANSAC vanishing points -> road VP, zenith and horizon.

The horizon is taken perpendicular to the zenith direction (through the principal point) and placed through the
horizontal VPs, as the usual Manhattan-world methods do; with no horizontal VP it falls back to the zenith's
polar line under an assumed focal length.
"""

from __future__ import annotations

import cv2
import numpy as np

from topview.vp.types import SceneGeometry, no_evidence, normalise_line, ray_angle_deg

MIN_SEGMENT_FRACTION = 0.025  # segments shorter than this share of the image diagonal are noise
#: ... except near-vertical ones of this many pixels, kept for the zenith: a 1080p traffic camera sees its
#: roadside posts and the legs of its street furniture 20-50 px tall (under 2.5% of its diagonal), and without
#: them one long, lens-bent lamp post at the frame's edge set the zenith (BrnoCompSpeed session1_center: focal
#: length 30% short)
ZENITH_MIN_SEGMENT_PX = 20.0
#: line support (total segment length) a VP needs, in image diagonals, before its confidence is not cut for lack
#: of evidence. Its share of the image's segments alone gave a blurred-noise frame (11 stray segments, 0.12-0.19
#: diagonals of support) confidence 1.0; real views measured here have 0.22-0.37 at the least (York, JamCam
#: clips, TfL stills) and 1.1-6.8 in the median
FULL_SUPPORT_DIAGONALS = 0.5
#: a road VP candidate must lie this close to the horizon (as the angle of its direction above or below the
#: horizon's plane, :func:`elevation_deg`): JamCam 07458 (Shaftesbury Ave) chose a VP 9 deg below its own
#: horizon, the lines of parked vehicles' roofs, and with it a road across the view and no focal length
ON_HORIZON_DEG = 3.0
#: weight of the zenith's own horizon (its polar line under the focal-length guess) beside the horizontal VPs'
#: in a handheld photograph (``looks_down=False``), whose focal length is near the image width. Two independent
#: estimates of the horizon's height: the horizontal VPs' weighted median wanders with a far VP, the polar line
#: with the focal length (its offset goes with f^2). Chosen by two-fold cross-validation on York Urban against the
#: horizon through YUD's own labelled VPs (not against ``gt_data.yml``, itself the polar line at f = 640 px):
#: 0.2 on both halves. A street camera's focal length is anything from 0.9 to 2.1 image widths
#: (BrnoCompSpeed), so there the VPs alone set the height
PHOTO_ZENITH_WEIGHT = 0.2
#: a street camera is mounted with its horizon within a few degrees of level (BrnoCompSpeed's truth-fitted cameras
#: roll 0.6-3.1 deg, the real JamCam night's zeniths 0-2.8 deg). A "zenith" that would roll the camera more is
#: another near-vertical family (branches, a lens-bent kerb) and is refused: half a pixel of shift or blur took
#: BrnoCompSpeed zeniths to rolls of 8.4-18.3 deg (focal lengths 0.5-1.9x the truth-fitted ones), where the
#: zeniths kept roll them at most 5.1 deg. Only for a camera looking obliquely down (:func:`_oblique`)
MAX_ZENITH_ROLL_DEG = 6.0


def detect_segments(image_bgr: np.ndarray, mask: np.ndarray | None = None, min_vertical_px: float | None = None,
                    vertical_deg: float = 75.0, lens=None, min_length_px: float | None = None) -> np.ndarray:
    """LSD segments (N, 4) as x1, y1, x2, y2, longest first; ``mask`` (non-zero = keep) filters midpoints.
    Segments shorter than :data:`MIN_SEGMENT_FRACTION` of the diagonal (or ``min_length_px`` when given) are
    dropped, unless ``min_vertical_px`` is given and they are near-vertical (over ``vertical_deg``) and at least
    that long.

    ``lens``: a distorted view's lens (anything with ``to_canvas(px)``, e.g.
    :class:`topview.camera.lens.DivisionLens`): the segments are found on the frame as it is and their endpoints
    moved onto the undistorted canvas. Resampling the image instead blurs it, and on BrnoCompSpeed a resampling
    that moves no pixel by more than a fraction (k = -0.01) already lost or moved zeniths (session3_left: 6.3% ->
    29% distance error)."""
    gray = image_bgr if image_bgr.ndim == 2 else cv2.cvtColor(image_bgr, cv2.COLOR_BGR2GRAY)
    lsd = cv2.createLineSegmentDetector(cv2.LSD_REFINE_STD)
    found = lsd.detect(gray)[0]
    if found is None:
        return np.zeros((0, 4))
    seg = found.reshape(-1, 4).astype(float)
    length = np.hypot(seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1])
    keep = length >= (MIN_SEGMENT_FRACTION * np.hypot(*gray.shape[:2]) if min_length_px is None else min_length_px)
    if min_vertical_px is not None:
        angle = np.degrees(np.arctan2(np.abs(seg[:, 3] - seg[:, 1]), np.abs(seg[:, 2] - seg[:, 0])))
        keep |= (length >= min_vertical_px) & (angle > vertical_deg)
    seg = seg[keep]
    if mask is not None and len(seg):
        mid = ((seg[:, :2] + seg[:, 2:]) / 2).astype(int)
        mid = np.clip(mid, 0, [mask.shape[1] - 1, mask.shape[0] - 1])
        seg = seg[mask[mid[:, 1], mid[:, 0]] > 0]
    if lens is not None and len(seg):
        seg = np.hstack([lens.to_canvas(seg[:, :2]), lens.to_canvas(seg[:, 2:])])
        seg = seg[np.isfinite(seg).all(1)]
    order = np.argsort(-np.hypot(seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1]))
    return seg[order]


def segment_lines(seg: np.ndarray) -> np.ndarray:
    """Homogeneous lines (N, 3) with unit normals."""
    p = np.column_stack([seg[:, :2], np.ones(len(seg))])
    q = np.column_stack([seg[:, 2:], np.ones(len(seg))])
    lines = np.cross(p, q)
    return lines / np.maximum(np.hypot(lines[:, 0], lines[:, 1]), 1e-12)[:, None]


def angular_residual(seg: np.ndarray, vps: np.ndarray) -> np.ndarray:
    """Angle (rad, in [0, pi/2]) between each segment and the line from its midpoint to each VP: (M, N).

    ``vps`` are homogeneous (M, 3), so VPs at infinity work.
    """
    mid = (seg[:, :2] + seg[:, 2:]) / 2
    d = seg[:, 2:] - seg[:, :2]
    d = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
    to_vp = vps[:, None, :2] - mid[None] * vps[:, None, 2:3]  # (M, N, 2)
    to_vp = to_vp / np.maximum(np.linalg.norm(to_vp, axis=2, keepdims=True), 1e-12)
    cos = np.abs(np.einsum("mnk,nk->mn", to_vp, d))
    return np.arccos(np.clip(cos, 0, 1))


def refine_vp(lines: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Point minimising the weighted squared distances to the lines (homogeneous, via SVD)."""
    a = lines * np.sqrt(weights)[:, None]
    _, _, vt = np.linalg.svd(a)
    v = vt[-1]
    return v / np.linalg.norm(v)


def ransac_vp(seg: np.ndarray, rng: np.random.Generator, iterations: int = 600, threshold_deg: float = 1.5,
              candidate: np.ndarray | None = None, max_y: float | None = None, min_y: float | None = None,
              votes: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, float]:
    """Best-supported VP of the segments: (homogeneous VP, inlier mask, supporting length).

    ``max_y``: only VPs above this image row (or at infinity) are considered, e.g. a road VP must lie above
    every point of the road seen by a camera looking down; ``min_y``: only VPs below it (or at infinity), e.g.
    that camera's zenith. ``votes``: each segment's weight in the vote instead of its length (e.g. one vote per
    vehicle shared by its features: the vote picks the family); the support returned is then the inliers' votes,
    and the refit on the inliers still weights each segment by its length alone (for precision every segment
    counts).
    """
    n = len(seg)
    if n < 2:
        return np.array([0.0, 0.0, 0.0]), np.zeros(n, bool), 0.0
    length = np.hypot(seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1])
    fit_weight = length
    if votes is not None:
        length = np.asarray(votes, float)
    lines = segment_lines(seg)
    p = length / length.sum()
    i = rng.choice(n, iterations, p=p)
    j = rng.choice(n, iterations, p=p)
    ok = i != j
    hyp = np.cross(lines[i[ok]], lines[j[ok]])
    hyp = hyp[np.linalg.norm(hyp, axis=1) > 1e-12]
    hyp = hyp / np.linalg.norm(hyp, axis=1, keepdims=True)
    if candidate is not None:
        hyp = np.vstack([hyp, candidate[None]])
    if max_y is not None or min_y is not None:
        w = hyp[:, 2]
        at_infinity = np.abs(w) < 1e-12
        y = hyp[:, 1] / np.where(at_infinity, 1, w)
        lo, hi = -np.inf if min_y is None else min_y, np.inf if max_y is None else max_y
        hyp = hyp[at_infinity | ((y > lo) & (y < hi))]
        if not len(hyp):
            return np.array([0.0, 0.0, 0.0]), np.zeros(n, bool), 0.0
    thr = np.radians(threshold_deg)
    res = angular_residual(seg, hyp)
    score = (length[None] * np.clip(1 - res / thr, 0, None)).sum(1)
    best = hyp[int(score.argmax())]
    inliers = angular_residual(seg, best[None])[0] < thr
    for _ in range(3):  # refine on inliers, re-select
        if inliers.sum() < 2:
            break
        best = refine_vp(lines[inliers], fit_weight[inliers])
        inliers = angular_residual(seg, best[None])[0] < thr
    return best, inliers, float(length[inliers].sum())


def _above_centre(v: np.ndarray, centre: np.ndarray) -> bool:
    """A finite VP above the image centre (a VP at infinity is neither)."""
    return abs(v[2]) > 1e-12 and v[1] / v[2] < centre[1]


def _zenith_roll_deg(zen: np.ndarray, centre: np.ndarray) -> float:
    """How far (deg) the direction from the principal point to a zenith (homogeneous) is off the image's
    vertical: the camera's roll, were it the zenith."""
    d = zen[:2] - centre * zen[2]
    return float(np.degrees(np.arctan2(abs(d[0]), abs(d[1]))))


def _oblique(zen: np.ndarray, centre: np.ndarray, width: int) -> bool:
    """Is a zenith (homogeneous) that of a camera looking obliquely down, over an image width from the principal
    point (tilted under about 45 deg)? A steeper camera's zenith is near the centre, its horizon far out of view,
    and its turn about the optical axis is how the ground was framed (ETH/BIWI Hotel: 6.5 deg at a tilt of about
    68 deg), not a level to keep."""
    d = zen[:2] - centre * zen[2]
    return bool(np.linalg.norm(d) > width * abs(zen[2]))


def _euclid(v: np.ndarray) -> np.ndarray:
    w = v[2] if abs(v[2]) > 1e-12 else 1e-12
    return v[:2] / w


def estimate_lines(image_bgr: np.ndarray, mask: np.ndarray | None = None, seed: int = 0,
                   focal_guess: float | None = None, road_vp_hint: np.ndarray | None = None,
                   threshold_deg: float = 1.5, max_vps: int = 4, iterations: int = 1500,
                   vertical_deg: float = 75.0, distance_scale: float = 1.0,
                   distance_power: float = 2.0, looks_down: bool = True, lens=None,
                   zenith_weight: float | None = None) -> SceneGeometry:
    """Road VP and horizon from line segments.

    Args:
        mask: optional region of interest (non-zero pixels), e.g. BrnoCompSpeed's ``video_mask.png``.
        focal_guess: focal length (px) for the zenith's own horizon (default: the image width): the horizon
            when no horizontal VP is found, and in a photograph (``looks_down=False``) a
            :data:`PHOTO_ZENITH_WEIGHT` share of it.
        road_vp_hint: a rough road VP (e.g. from tracks); the line VP nearest to it in angle is chosen.
        looks_down: the camera looks down at the ground (every street camera does): world verticals then meet
            below the image centre, so near-vertical segments meeting above it are ground lines seen steeply
            from above (a road or a walkway running up the image). Their VP joins the horizontal ones (refitted
            with a horizontal VP in the same direction: the same road), the zenith is searched again among the
            other near-vertical segments, and the horizon is kept above the principal point. False for handheld
            photographs (York Urban), whose horizon also leans on the zenith's (see ``focal_guess``).
        lens: a distorted view's lens (see :func:`detect_segments`); the result is on its undistorted canvas.
        zenith_weight: share of the horizon's height taken from the zenith's polar line when horizontal VPs are
            found (default :data:`PHOTO_ZENITH_WEIGHT` for a photograph, 0 for a street camera). Both heights
            are kept in ``extra["horizon_offsets_px"]`` (along its ``direction``, the zenith's, from the image
            centre), so an evaluation can weigh them afresh without another run.
    """
    h, w = image_bgr.shape[:2] if lens is None else lens.canvas_size[::-1]
    seg = detect_segments(image_bgr, mask, ZENITH_MIN_SEGMENT_PX, vertical_deg, lens=lens)
    if len(seg) < 4:
        return no_evidence(w, h, "lines", f"only {len(seg)} line segments")
    rng = np.random.default_rng(seed)
    length = np.hypot(seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1])
    angle = np.degrees(np.arctan2(np.abs(seg[:, 3] - seg[:, 1]), np.abs(seg[:, 2] - seg[:, 0])))
    centre = np.array([w / 2, h / 2])
    # zenith from near-vertical segments
    vertical = angle > vertical_deg
    zen, zen_in, zen_len = (ransac_vp(seg[vertical], rng, iterations, threshold_deg) if vertical.sum() >= 2
                            else (None, None, 0.0))
    vps = []
    free = ~vertical
    steep_ground = None  # near-vertical ground lines (their mask over all segments)
    zenith_pool = vertical  # the segments the zenith is drawn from
    if looks_down and zen is not None and zen_in.sum() >= 3 and _above_centre(zen, centre):
        steep_ground = np.zeros(len(seg), bool)
        steep_ground[np.flatnonzero(vertical)[zen_in]] = True
        vps.append((zen, zen_len, int(zen_in.sum())))
        zenith_pool = vertical & ~steep_ground
        zen, zen_in, zen_len = ((ransac_vp(seg[zenith_pool], rng, iterations, threshold_deg)
                                 if zenith_pool.sum() >= 2 else (None, None, 0.0)))
        if zen is not None and (zen_in.sum() < 3 or _above_centre(zen, centre)):
            zen, zen_in, zen_len = None, None, 0.0
    # horizontal VPs, one after another on what is left
    for _ in range(max_vps):
        if free.sum() < 3:
            break
        v, inl, support = ransac_vp(seg[free], rng, iterations, threshold_deg)
        if inl.sum() < 3:
            break
        idx = np.flatnonzero(free)
        same_road = steep_ground is not None and ray_angle_deg(_euclid(vps[0][0]), _euclid(v), w, h) < 2 * threshold_deg
        if same_road:
            # the same road seen in its steep and its shallow lines: one VP refitted on both
            both = steep_ground.copy()
            both[idx[inl]] = True
            vz = refine_vp(segment_lines(seg[both]), length[both])
            vps[0] = (vz, float(length[both].sum()), int(both.sum()))
            steep_ground = both
        else:
            vps.append((v, support, int(inl.sum())))
        free[idx[inl]] = False
    if not vps:
        return no_evidence(w, h, "lines", "no vanishing point with support")
    if looks_down and zen is not None:
        zen, zen_in, zen_len = _zenith_without_ground_lines(seg[zenith_pool], zen, zen_in, zen_len,
                                                            [(v, s) for v, s, _ in vps], centre, rng, iterations,
                                                            threshold_deg)
    refused = None
    if looks_down and zen is not None and _oblique(zen, centre, w):
        roll = _zenith_roll_deg(zen, centre)
        if roll > MAX_ZENITH_ROLL_DEG:
            refused = {"zenith": _euclid(zen).tolist(), "roll_deg": roll}
            zen, zen_in, zen_len = None, None, 0.0
    # zenith direction (from the principal point); vertical when no zenith was found
    if zen is not None and zen_in.sum() >= 3:
        zdir = zen[:2] - centre * zen[2]
        zdir = zdir / np.linalg.norm(zdir)
        if zdir[1] < 0:  # point "down" (image +y)
            zdir = -zdir
    else:
        zdir = np.array([0.0, 1.0])
    # horizon: normal along the zenith direction, through the support-weighted finite horizontal VPs
    finite = [(v, s) for v, s, _ in vps if abs(v[2]) > 1e-9 and np.linalg.norm(_euclid(v) - centre) < 20 * max(w, h)]
    if zen is not None and zen_in.sum() >= 3 and abs(zen[2]) > 1e-12:
        # a horizontal VP v and the zenith z are orthogonal directions: f^2 = -(v - c).(z - c) must be plausible
        zc = _euclid(zen) - centre
        plausible = [(v, s) for v, s in finite
                     if (0.3 * w) ** 2 < -((_euclid(v) - centre) @ zc) < (4.0 * w) ** 2]
        finite = plausible or finite
    if looks_down:
        # a camera looking down has its horizon above the principal point
        finite = [(v, s) for v, s in finite if (_euclid(v) - centre) @ zdir < 0] or finite
    # the zenith's own horizon under the focal-length guess, and how much of the height it sets
    polar = (_polar_offset(zen, centre, zdir, focal_guess or float(w))
             if zen is not None and abs(zen[2]) > 1e-12 else None)
    zenith_share = zenith_weight if zenith_weight is not None else (0.0 if looks_down else PHOTO_ZENITH_WEIGHT)
    vp_offset = None
    if finite:
        pts = np.array([_euclid(v) - centre for v, _ in finite])
        dist = np.linalg.norm(pts, axis=1)
        # a far VP's position is uncertain in proportion to its distance: weight support by 1 / (1 + (d/w)^2)
        weights = np.array([s for _, s in finite]) / (1 + (dist / (distance_scale * w)) ** distance_power)
        offsets = pts @ zdir
        order = np.argsort(offsets)
        cum = np.cumsum(weights[order])
        offset = vp_offset = float(offsets[order][np.searchsorted(cum, cum[-1] / 2)])
        if polar is not None and zen_in.sum() < 3:
            polar = None  # too weak a zenith to set a height beside the VPs (nor the horizon's direction)
        if zenith_share and polar is not None:
            offset = (1 - zenith_share) * vp_offset + zenith_share * polar
    else:
        offset = polar if polar is not None else 0.0
    horizon = horizon_at(offset, zdir, w, h)
    # the road VP: the best-supported VP in the lower half (where the road is), or the one nearest a hint;
    # looking down, only among the VPs on the horizon (a ground direction's VP lies on it)
    cands = [v for v, _, _ in vps]
    low = seg[:, 1] + seg[:, 3] > h  # midpoint in the lower half
    on_horizon = [not looks_down or abs(elevation_deg(v, horizon, w, h)) <= ON_HORIZON_DEG for v in cands]
    eligible = [i for i, ok in enumerate(on_horizon) if ok] or list(range(len(cands)))
    road = max(eligible, key=lambda i: float(length[low][angular_residual(seg[low], cands[i][None])[0]
                                                           < np.radians(1.5)].sum()))
    total = float(length.sum())
    geometry = SceneGeometry(_euclid(cands[road]), horizon, "lines", 0.0,
                             {"vps": [_euclid(v).tolist() for v in cands], "support": [s for _, s, _ in vps],
                              "on_horizon": on_horizon,
                              "total_length": total, "zenith": None if zen is None else _euclid(zen).tolist(),
                              "zenith_refused": refused,
                              "segments": int(len(seg)), "diagonal": float(np.hypot(w, h)),
                              "horizon_offsets_px": {"horizontal_vps": vp_offset, "zenith_polar": polar,
                                                     "zenith_weight": float(zenith_share),
                                                     "direction": zdir.tolist()}})
    geometry.confidence = _confidence(geometry, road)
    return with_road_vp(geometry, road_vp_hint, w, h) if road_vp_hint is not None else geometry


def horizon_at(offset: float, direction, width: int, height: int) -> np.ndarray:
    """The horizon normal to ``direction`` (the zenith's, unit) at ``offset`` px along it from the image centre:
    how :func:`estimate_lines` places it, and how ``extra["horizon_offsets_px"]`` rebuilds it."""
    zdir = np.asarray(direction, float)
    point = np.array([width / 2, height / 2]) + offset * zdir
    return normalise_line([zdir[0], zdir[1], -(zdir @ point)])


def _polar_offset(zen: np.ndarray, centre: np.ndarray, zdir: np.ndarray, focal_px: float) -> float:
    """Signed offset along ``zdir`` from the principal point of the zenith's polar line under ``focal_px``: the
    horizon a camera of that focal length sees, opposite the zenith at f^2 / its distance."""
    zc = _euclid(zen) - centre
    return float(-focal_px * focal_px / max(np.linalg.norm(zc), 1e-9) * np.sign(zc @ zdir))


def elevation_deg(vp, horizon, width: int, height: int, focal_px: float | None = None) -> float:
    """Angle (deg) between the direction of a VP (homogeneous or x, y) and the plane of the ``horizon``, seen by a
    camera of ``focal_px`` (default: a 60-degree field of view, the widest a traffic camera usually has, which
    gives the largest angles) with a centred principal point. 0 for a direction on the ground plane; VPs at any
    distance, even at infinity, are measured alike (a pixel distance to the horizon is not: it grows with the
    VP's own distance)."""
    f = focal_px or width / 2 / np.tan(np.radians(30.0))
    cx, cy = width / 2, height / 2
    v = np.asarray(vp, float)
    v = np.append(v, 1.0) if len(v) == 2 else v
    ray = np.array([v[0] - cx * v[2], v[1] - cy * v[2], f * v[2]])
    a, b, c = horizon
    normal = np.array([f * a, f * b, a * cx + b * cy + c])
    sin = abs(normal @ ray) / max(np.linalg.norm(normal) * np.linalg.norm(ray), 1e-12)
    return float(np.degrees(np.arcsin(np.clip(sin, 0, 1))))


def _zenith_without_ground_lines(vseg, zen, zen_in, zen_len, horizontal_vps, centre, rng, iterations,
                                 threshold_deg):
    """The zenith again without the near-vertical segments that run to the road VP (the best-supported
    horizontal VP above the image centre); ``horizontal_vps`` are (homogeneous VP, support) pairs.

    A kerb or lane line running up the image is nearly vertical, long, and lies on the ground: in the zenith's
    RANSAC it outweighs the short edges of poles and buildings and drags the zenith toward itself (seen on a
    synthetic junction: the zenith 580 px from the truth, the focal length from it 17% short).
    """
    ground = [(v, s) for v, s in horizontal_vps if _above_centre(v, centre)]
    if not ground or len(vseg) < 2:
        return zen, zen_in, zen_len
    road = max(ground, key=lambda vs: vs[1])[0]
    # on a line to the road VP within the inlier threshold (half of it let a guard rail along the road, bent
    # 0.8-1.3 deg off it by the lens, set the zenith of BrnoCompSpeed session2_left: focal length 36% short, now
    # 18% long); a post standing right below the road VP is lost with them, but it cannot tell the two apart anyway
    steep = angular_residual(vseg, road[None])[0] < np.radians(threshold_deg)
    if not steep.any() or (~steep).sum() < 3:
        return zen, zen_in, zen_len
    z, inl, support = ransac_vp(vseg[~steep], rng, iterations, threshold_deg, min_y=centre[1])
    if inl.sum() < 3:
        return zen, zen_in, zen_len
    return z, inl, support


def _confidence(geometry: SceneGeometry, index: int) -> float:
    """The VP's share of all segment length (a third or more counts in full), cut where its support is under
    :data:`FULL_SUPPORT_DIAGONALS` image diagonals: a few stray segments agree with some VP by chance."""
    support = geometry.extra["support"][index]
    share = np.clip(support / max(geometry.extra["total_length"], 1e-9) * 3, 0, 1)
    amount = np.clip(support / (FULL_SUPPORT_DIAGONALS * geometry.extra["diagonal"]), 0, 1)
    return float(share * amount)


def ground_candidates(geometry: SceneGeometry) -> list[int]:
    """Indices of the line VPs that can be ground directions (the road's, or a second horizontal VP's): those
    on the horizon (:data:`ON_HORIZON_DEG`), or all of them when none is."""
    n = len(geometry.extra.get("vps") or [])
    flags = geometry.extra.get("on_horizon") or [True] * n
    return [i for i in range(n) if flags[i]] or list(range(n))


def with_road_vp(geometry: SceneGeometry, hint, width: int, height: int) -> SceneGeometry:
    """The same line evidence with the road VP re-chosen: the ground candidate (:func:`ground_candidates`)
    nearest ``hint`` in angle, seen from the image's bottom centre (no second RANSAC run)."""
    index = np.asarray(ground_candidates(geometry), int)
    if not len(index):
        return geometry
    cands = np.asarray(geometry.extra["vps"], float)
    base = np.array([width / 2, height])
    u = cands[index] - base
    v = np.asarray(hint, float) - base
    cos = (u @ v) / np.maximum(np.linalg.norm(u, axis=1) * np.linalg.norm(v), 1e-12)
    i = int(index[np.argmax(cos)])
    out = SceneGeometry(cands[i], geometry.horizon, geometry.method, 0.0, dict(geometry.extra))
    out.confidence = _confidence(out, i)
    return out
