"""How far the automatic focal length moves when the same view is resampled by half a pixel.

The focal length of a metric camera comes from the zenith (near-vertical segments: posts, poles, building
edges) or a second horizontal VP, and both rest on short LSD segments. Where a view has few of them, half a pixel
of resampling finds other segments, another zenith and another focal length: on BrnoCompSpeed, session3_center
gives 0.83x the true focal length as recorded, 1.71x shifted by half a pixel and 0.61x blurred by 0.5 px. No
choice among such estimates measured better (their median, pooled segments), so the calibration keeps its own
and says how far apart they were: ``stability`` in ``calibration.json``, and a confidence cut in proportion.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from topview.camera.calibrate import pick_vp2, unit_camera
from topview.vp.lines import estimate_lines, with_road_vp


def _shift(dx: float, dy: float):
    m = np.float32([[1, 0, dx], [0, 1, dy]])
    return lambda img: cv2.warpAffine(img, m, img.shape[1::-1], flags=cv2.INTER_LINEAR,
                                      borderMode=cv2.BORDER_REPLICATE)


#: resamplings that move no scene point: what a stable estimate must not notice (the shifts are undone on the
#: segments, so the copies describe the same pixels)
RESAMPLINGS = {
    "shifted 0.5 px right": ((0.5, 0.0), _shift(0.5, 0.0)),
    "shifted 0.5 px down": ((0.0, 0.5), _shift(0.0, 0.5)),
    "blurred 0.5 px": ((0.0, 0.0), lambda img: cv2.GaussianBlur(img, (0, 0), 0.5)),
}
#: largest / smallest focal length over the copies above which the focal length is called unstable. The seven
#: BrnoCompSpeed views whose focal length stays within 5% measure 6.2% mean distance error (4.5% with the Czech
#: broken-line standards given), the five that move 1.33-4.4x 11.8% (6.3%) (``pipelines/evaluate_geometry.py
#: --only brno``); a focal length from the field-of-view prior is stable and says nothing, which the confidence
#: already tells
UNSTABLE_RATIO = 1.2


@dataclass(frozen=True)
class FocalStability:
    """The focal length (px) and tilt (deg) of the view as calibrated and of each resampled copy."""

    focal_px: dict[str, float]
    tilt_deg: dict[str, float]
    focal_source: dict[str, str]

    @property
    def ratio(self) -> float:
        f = np.array(list(self.focal_px.values()))
        return float(f.max() / f.min())

    @property
    def stable(self) -> bool:
        return self.ratio <= UNSTABLE_RATIO

    @property
    def confidence_factor(self) -> float:
        """1 for a stable focal length, else in inverse proportion to its spread."""
        return float(min(1.0, UNSTABLE_RATIO / self.ratio))

    def as_json(self) -> dict:
        return {"focal_ratio": self.ratio, "stable": self.stable, "focal_px": self.focal_px,
                "tilt_deg": self.tilt_deg, "focal_source": self.focal_source}

    def describe(self) -> str:
        return f"focal length {'stable' if self.stable else 'unstable'} under resampling " \
               f"({focal_copies(self.as_json())}: {self.ratio:.2f}x)"


def focal_copies(record: dict) -> str:
    """"as calibrated 3231 px, shifted 0.5 px right 812 px, ...": the focal lengths of a ``stability`` record
    (:meth:`FocalStability.as_json`, as ``calibration.json`` keeps it), for warnings and the recording."""
    return ", ".join(f"{name} {f:.0f} px" for name, f in record["focal_px"].items())


def focal_stability(frame_bgr: np.ndarray, vp, focal_px: float, tilt_deg: float, focal_source: str,
                    lens=None, mask: np.ndarray | None = None) -> FocalStability:
    """Re-estimate the line geometry and the focal length on each of :data:`RESAMPLINGS` of ``frame_bgr``
    (the road VP re-chosen nearest ``vp``, the calibration's own), beside the calibration's ``focal_px`` and
    ``tilt_deg``. ``lens`` and ``mask`` as the calibration had them: the copies are then on the same canvas."""
    focal, tilt, source = {"as calibrated": float(focal_px)}, {"as calibrated": float(tilt_deg)}, \
        {"as calibrated": focal_source}
    w, h = (frame_bgr.shape[1], frame_bgr.shape[0]) if lens is None else lens.canvas_size
    for name, ((dx, dy), resample) in RESAMPLINGS.items():
        g = estimate_lines(resample(frame_bgr), mask=mask, lens=lens)
        g = with_road_vp(g, np.asarray(vp, float) + [dx, dy], w, h)
        # back to the frame's pixels: a shifted copy's VPs sit (dx, dy) further on (exact without a lens; with
        # one, within the shift, which no focal length notices)
        vp_i = g.vp - [dx, dy]
        zen = g.extra.get("zenith")
        zen = None if zen is None else np.asarray(zen, float) - [dx, dy]
        vp2 = pick_vp2(g, w, h)
        vp2 = None if vp2 is None else np.asarray(vp2, float) - [dx, dy]
        a, b, c = g.horizon
        horizon = np.array([a, b, c + a * dx + b * dy])
        cam, ev = unit_camera(vp_i, horizon, w, h, vp2=vp2, zenith=zen)
        focal[name], tilt[name], source[name] = float(cam.focal_px), float(cam.tilt_deg), ev["focal_source"]
    return FocalStability(focal, tilt, source)
