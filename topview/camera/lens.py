"""Radial lens distortion: a one-parameter division model, estimated from one frame's line segments.

Most JamCams are close to pinholes, but some are fisheyes (camera 07450, Piccadilly Circus, has a round vignette
and bent building edges): a pinhole calibration of such a view is wrong everywhere but in the middle. The division
model (Fitzgibbon 2001) maps a distorted point at normalised radius ``r`` from the image centre to
``centre + (p - centre) / (1 + k r^2)``; ``k < 0`` is barrel (fisheye) distortion. Radii are normalised by the
half-diagonal, so ``k`` does not depend on the frame size. Both directions are closed-form.

The undistorted *canvas* keeps the frame's resolution in the middle and is as much larger as the frame's left and
right edge midpoints move out (a barrel lens' corrected view is wider than its frame); the camera model of a
distorted view lives in canvas pixels, and :class:`DivisionLens` converts between them and the frame's pixels.

Estimation: LSD breaks the image of a straight line bent by the lens into chords that meet end to end at a small
angle. For each ``k`` on a grid the chords' endpoints are undistorted and the angle between the chords of each such
pair is measured; the lens is the ``k`` that straightens them most (length-weighted mean, each bend capped: a
curved kerb is bent under every ``k``). It is applied only when resampling the pairs keeps it away from 0 (its
90% bootstrap interval excludes 0) and it is not near a pinhole, so that noise does not bend a pinhole view.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

K_GRID = np.round(np.arange(-1.5, 0.301, 0.05), 2)
#: |k| below this is left uncorrected. The pinhole views measured here estimate -0.15 to +0.05 (BrnoCompSpeed)
#: and -0.1 to +0.05 (JamCams), and correcting that little did more harm than good on BrnoCompSpeed: the zenith,
#: found from short vertical segments, flips (session2_center at k = -0.05: 2.2% -> 60% mean distance error,
#: session1_left at -0.1: 2.7% -> 51%, session0_left at its own estimate +0.05: 6.7% -> 82%). The cost: a real
#: mild distortion stays (synthetic scenes at k = -0.1 / -0.2, uncorrected: 6.8 / 13.0 m median BEV error within
#: 40 m). A fisheye is well beyond: camera 07450's wide view estimates -0.55 and -0.5 (its two clips)
MIN_K = 0.3
MIN_PAIRS = 20
MIN_SHORT_SIDE_PX = 576  # smaller frames are upsampled before LSD (see estimate_lens)
BOOTSTRAP = 200  # resamples of the chord pairs for the interval of k
OVERLAY_BAND = 0.12  # top and bottom share of the frame left out: TfL's caption bars are drawn after the lens


@dataclass(frozen=True)
class DivisionLens:
    """Division-model lens of a ``width`` x ``height`` frame; ``k`` in half-diagonal units."""

    k: float
    width: int
    height: int

    @property
    def _centre(self) -> np.ndarray:
        return np.array([self.width / 2, self.height / 2])

    @property
    def _radius(self) -> float:
        return float(np.hypot(self.width / 2, self.height / 2))

    @property
    def zoom(self) -> float:
        """Undistorted radius of the frame's edge midpoints over their distorted radius (> 1 for barrel)."""
        rd = (self.width / 2) / self._radius
        return float(1.0 / (1 + self.k * rd ** 2))

    @property
    def canvas_size(self) -> tuple[int, int]:
        """(width, height) of the undistorted canvas: the frame's, times the zoom, so that the middle of the view
        keeps the frame's resolution (a same-sized canvas squeezed the middle of a k = -0.8 view to half)."""
        return int(round(self.width * self.zoom)), int(round(self.height * self.zoom))

    @property
    def _canvas_centre(self) -> np.ndarray:
        w, h = self.canvas_size
        return np.array([w / 2, h / 2])

    @property
    def pinhole_scale(self) -> float:
        """Canvas pixels per pixel of a pinhole image of the frame's size and centre scale (1 up to rounding)."""
        return self.canvas_size[0] / self.width / self.zoom

    def to_canvas(self, px) -> np.ndarray:
        """Frame pixels (N, 2) -> undistorted canvas pixels; NaN where the model folds over (beyond the radius
        where ``1 + k r^2`` reaches 0: the black rim of a fisheye)."""
        p = np.asarray(px, float).reshape(-1, 2)
        q = (p - self._centre) / self._radius
        denom = 1 + self.k * (q ** 2).sum(1, keepdims=True)
        with np.errstate(divide="ignore", invalid="ignore"):
            out = self._canvas_centre + q / denom * self._radius * self.pinhole_scale
        out[(denom <= 0.05).ravel()] = np.nan
        return out

    def to_frame(self, px) -> np.ndarray:
        """Undistorted canvas pixels (N, 2) -> frame pixels (the inverse of :meth:`to_canvas`)."""
        p = np.asarray(px, float).reshape(-1, 2)
        u = (p - self._canvas_centre) / (self._radius * self.pinhole_scale)  # undistorted, normalised
        ru = np.linalg.norm(u, axis=1, keepdims=True)
        if abs(self.k) < 1e-12:
            return self._centre + u * self._radius
        disc = 1 - 4 * self.k * ru ** 2
        with np.errstate(divide="ignore", invalid="ignore"):
            rd = (1 - np.sqrt(np.where(disc >= 0, disc, np.nan))) / (2 * self.k * ru)
            scale = np.where(ru > 1e-12, rd / ru, 1.0)
        return self._centre + u * scale * self._radius

    def polyline_to_frame(self, line, samples: int = 64) -> np.ndarray:
        """Frame pixels of a straight canvas line ``a*x + b*y + c = 0`` (e.g. the horizon) across the canvas
        width: a bent polyline on the frame (rows with NaN are where the model does not reach)."""
        a, b, c = (float(v) for v in line)
        if abs(b) < 1e-12:
            return np.zeros((0, 2))
        x = np.linspace(0, self.canvas_size[0], samples)
        return self.to_frame(np.column_stack([x, -(a * x + c) / b]))

    def boxes_to_canvas(self, boxes: np.ndarray, samples: int = 5) -> np.ndarray:
        """Axis-aligned boxes (N, 4: x1, y1, x2, y2) in frame pixels -> the canvas boxes bounding their edges
        (each edge sampled at ``samples`` points: a straight edge of the frame is a curve on the canvas)."""
        b = np.asarray(boxes, float).reshape(-1, 4)
        if not len(b):
            return np.zeros((0, 4))
        edges = box_edge_points(b, samples)
        c = self.to_canvas(edges.reshape(-1, 2)).reshape(edges.shape)
        out = bounds(c)
        out[np.isnan(c).any((1, 2))] = np.nan
        return out

    # -- the forward model, to simulate a lens on pinhole images (synthetic scenes, tests) ----------------------
    def pinhole_to_frame(self, px) -> np.ndarray:
        """Where this lens puts points (N, 2) of a pinhole image of the frame's size and centre scale."""
        p = np.asarray(px, float).reshape(-1, 2)
        return self.to_frame(self._canvas_centre + (p - self._centre) * self.pinhole_scale)

    def distort_pinhole_image(self, image: np.ndarray) -> np.ndarray:
        """What this lens shows of a pinhole ``image`` of the frame's size (black beyond it)."""
        u, v = np.meshgrid(np.arange(self.width, dtype=np.float64), np.arange(self.height, dtype=np.float64))
        canvas = self.to_canvas(np.column_stack([u.ravel(), v.ravel()]))
        src = self._centre + (canvas - self._canvas_centre) / self.pinhole_scale
        src = np.nan_to_num(src, nan=-1.0).reshape(self.height, self.width, 2).astype(np.float32)
        return cv2.remap(image, src[..., 0], src[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)

    def as_json(self) -> dict:
        return {"model": "division", "k": self.k, "zoom": self.zoom, "image_size": [self.width, self.height],
                "canvas_size": list(self.canvas_size)}


def box_edge_points(boxes: np.ndarray, samples: int) -> np.ndarray:
    """(N, 4 * samples, 2) points along the four edges of axis-aligned boxes (N, 4: x1, y1, x2, y2): a straight
    edge of one image is a curve in the other, so a box is carried across a lens by its edges."""
    b = np.asarray(boxes, float).reshape(-1, 4)
    t = np.linspace(0, 1, samples)
    xs = b[:, [0]] + (b[:, [2]] - b[:, [0]]) * t
    ys = b[:, [1]] + (b[:, [3]] - b[:, [1]]) * t
    ones = np.ones_like(t)
    edge_x = np.hstack([xs, xs, b[:, [0]] * ones, b[:, [2]] * ones])
    edge_y = np.hstack([b[:, [1]] * ones, b[:, [3]] * ones, ys, ys])
    return np.stack([edge_x, edge_y], -1)


def bounds(points: np.ndarray) -> np.ndarray:
    """(N, 4) x1, y1, x2, y2 bounding each row of points (N, M, 2)."""
    with np.errstate(invalid="ignore"):
        return np.column_stack([points[..., 0].min(1), points[..., 1].min(1), points[..., 0].max(1),
                                points[..., 1].max(1)])


def dark_surround_mask(image_bgr: np.ndarray, level: int = 10, margin_px: int = 4) -> np.ndarray:
    """uint8 mask (255 = kept) without the black surround of a fisheye (its round vignette), or of a view
    resampled through a lens, and ``margin_px`` around it: near-black regions that touch the frame's border.
    Their edge is a bent line that no undistortion straightens (or, for a resampled view, the straight edge of
    the source image), not a scene edge."""
    gray = image_bgr if image_bgr.ndim == 2 else cv2.cvtColor(image_bgr, cv2.COLOR_BGR2GRAY)
    dark = (gray < level).astype(np.uint8)
    _, labels = cv2.connectedComponents(dark, connectivity=4)
    border = np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))
    surround = np.isin(labels, border[border > 0]) & (dark > 0)
    if margin_px > 0:
        surround = cv2.dilate(surround.astype(np.uint8), np.ones((2 * margin_px + 1,) * 2, np.uint8)) > 0
    return np.where(surround, 0, 255).astype(np.uint8)


@dataclass(frozen=True)
class LensEstimate:
    """What :func:`estimate_lens` found: the best ``k``, whether it is applied, and the evidence."""

    k: float
    applied: bool
    pairs: int
    interval: tuple[float, float]  # 5th and 95th percentile of k over resampled chord pairs
    bend_deg: float  # the pairs' mean bend at k
    bend_at_zero_deg: float
    reason: str

    def lens(self, width: int, height: int) -> DivisionLens | None:
        return DivisionLens(self.k, width, height) if self.applied else None

    def as_json(self) -> dict:
        return {"k": self.k, "applied": self.applied, "chord_pairs": self.pairs, "interval_90": list(self.interval),
                "bend_deg": round(self.bend_deg, 3), "bend_at_zero_deg": round(self.bend_at_zero_deg, 3),
                "reason": self.reason}


def _segments(gray: np.ndarray, min_fraction: float = 0.012) -> np.ndarray:
    h, w = gray.shape[:2]
    found = cv2.createLineSegmentDetector(cv2.LSD_REFINE_STD).detect(gray)[0]
    if found is None:
        return np.zeros((0, 4))
    s = found.reshape(-1, 4).astype(float)
    length = np.hypot(s[:, 2] - s[:, 0], s[:, 3] - s[:, 1])
    mid_y = (s[:, 1] + s[:, 3]) / 2
    keep = (length > min_fraction * np.hypot(w, h)) & (mid_y > OVERLAY_BAND * h) & (mid_y < (1 - OVERLAY_BAND) * h)
    return s[keep]


def chord_pairs(seg: np.ndarray, width: int, height: int, gap: float = 0.03, max_deg: float = 8.0,
                lateral_px: float = 2.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pairs of segments that continue each other end to end (one bent line's chords): indices i, j and the
    shorter one's length as the pair's weight. The meeting ends are within ``gap`` image diagonals, the
    directions within ``max_deg``, and each meeting end within ``lateral_px`` of the other segment's line."""
    n = len(seg)
    if n < 2:
        return np.zeros(0, int), np.zeros(0, int), np.zeros(0)
    ends = np.stack([seg[:, :2], seg[:, 2:]], 1)  # (n, 2, 2)
    u = ends[:, 1] - ends[:, 0]
    length = np.linalg.norm(u, axis=1)
    u = u / np.maximum(length, 1e-12)[:, None]
    d = np.linalg.norm(ends[:, None, :, None] - ends[None, :, None, :], axis=-1).reshape(n, n, 4)
    which, dmin = d.argmin(-1), d.min(-1)
    ok = (dmin < gap * np.hypot(width, height)) & (np.abs(u @ u.T) > np.cos(np.radians(max_deg)))
    i, j = np.nonzero(np.triu(ok, 1))
    k = which[i, j]
    ei, ej = k // 2, k % 2
    meet_i, meet_j = ends[i, ei], ends[j, ej]
    far_i, far_j = ends[i, 1 - ei], ends[j, 1 - ej]
    # end to end, not side by side: the far ends are farther apart than either segment is long
    span = np.linalg.norm(far_i - far_j, axis=1)
    keep = span > np.maximum(length[i], length[j]) + 0.5 * dmin[i, j]
    n_i = np.column_stack([-u[i, 1], u[i, 0]])
    n_j = np.column_stack([-u[j, 1], u[j, 0]])
    lateral = np.maximum(np.abs(((meet_j - meet_i) * n_i).sum(1)), np.abs(((meet_i - meet_j) * n_j).sum(1)))
    keep &= lateral < lateral_px + 0.05 * dmin[i, j]
    return i[keep], j[keep], np.minimum(length[i], length[j])[keep]


def _pair_bends(seg: np.ndarray, i: np.ndarray, j: np.ndarray, width: int, height: int, k: float) -> np.ndarray:
    """Angle (deg) between the two undistorted chords of each pair under lens ``k``."""
    lens = DivisionLens(k, width, height)
    a, b = lens.to_canvas(seg[:, :2]), lens.to_canvas(seg[:, 2:])
    u = b - a
    u = u / np.maximum(np.linalg.norm(u, axis=1, keepdims=True), 1e-12)
    cos = np.abs((u[i] * u[j]).sum(1))
    return np.nan_to_num(np.degrees(np.arccos(np.clip(cos, 0, 1))), nan=90.0)


def estimate_lens(image_bgr: np.ndarray, cap_deg: float = 6.0, seed: int = 0) -> LensEstimate:
    """The division-model ``k`` that best straightens the frame's bent chords, and whether to apply it.

    Measured by distorting real near-pinhole JamCam frames (labelled clips 03601, 07355) and rendered scenes with
    a known ``k``: see ``tests/test_lens.py`` and ``pipelines/evaluate_geometry.py --lens-k K``.
    """
    gray = image_bgr if image_bgr.ndim == 2 else cv2.cvtColor(image_bgr, cv2.COLOR_BGR2GRAY)
    # LSD finds 2.5-4x the chords on a JamCam's 352 x 288 frame doubled (a fisheye's bent edges are cut short at
    # its own size: the two clips of camera 07450's wide view gave 38-39 pairs and no resolved k, doubled -0.60
    # and -0.55); k is in half-diagonal units, so the same at any size
    up = int(np.ceil(MIN_SHORT_SIDE_PX / min(gray.shape[:2])))
    if up > 1:
        gray = cv2.resize(gray, None, fx=up, fy=up, interpolation=cv2.INTER_CUBIC)
    h, w = gray.shape[:2]
    seg = _segments(gray)
    i, j, weight = chord_pairs(seg, w, h)
    if len(i) < MIN_PAIRS:
        return LensEstimate(0.0, False, int(len(i)), (0.0, 0.0), 0.0, 0.0,
                            f"only {len(i)} chord pairs (< {MIN_PAIRS})")
    bends = np.stack([np.minimum(_pair_bends(seg, i, j, w, h, k), cap_deg) for k in K_GRID])  # (grid, pairs)
    score = (bends * weight).sum(1) / weight.sum()
    best = int(score.argmin())
    zero = int(np.flatnonzero(K_GRID == 0.0)[0])
    k = float(K_GRID[best])
    # Poisson bootstrap over the pairs: each resample reweights them, the grid's argmin is its k
    counts = np.random.default_rng(seed).poisson(1.0, (BOOTSTRAP, len(i))) * weight
    k_boot = K_GRID[np.argmin(counts @ bends.T, axis=1)]
    lo, hi = (float(v) for v in np.percentile(k_boot, [5, 95]))
    common = dict(pairs=int(len(i)), interval=(lo, hi), bend_deg=float(score[best]),
                  bend_at_zero_deg=float(score[zero]))
    if best in (0, len(K_GRID) - 1):
        return LensEstimate(k, False, reason=f"k at the end of the search range ({k:+.2f}): unresolved", **common)
    if abs(k) < MIN_K:
        return LensEstimate(k, False, reason=f"|k| = {abs(k):.2f} < {MIN_K}: near a pinhole", **common)
    if lo <= 0.0 <= hi:
        return LensEstimate(k, False, reason=f"resampled chord pairs put k anywhere in [{lo:+.2f}, {hi:+.2f}], "
                            "0 included", **common)
    return LensEstimate(k, True, reason="barrel distortion" if k < 0 else "pincushion distortion", **common)
