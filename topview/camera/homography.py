"""Plane-to-plane cameras: the paper's VP-derived trapezoid (manual z / x values) and surveyed homographies.

Both expose the same ``to_ground`` / ``to_image`` as the metric :class:`~topview.camera.calibrate.Calibration`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np


@dataclass
class HomographyCamera:
    """``H`` maps image pixels to ground coordinates (metres for explicit, BEV units for paper mode)."""

    H: np.ndarray
    mode: str
    confidence: float
    width: int
    height: int
    evidence: dict = field(default_factory=dict)

    def to_ground(self, px) -> np.ndarray:
        px = np.asarray(px, float).reshape(-1, 2)
        g = np.column_stack([px, np.ones(len(px))]) @ self.H.T
        with np.errstate(divide="ignore", invalid="ignore"):
            xy = g[:, :2] / g[:, 2:3]
        horizon = self.H[2]  # pixels where the ground point goes to infinity, and beyond: NaN
        xy[(np.column_stack([px, np.ones(len(px))]) @ horizon) * np.sign(horizon @ [self.width / 2, self.height, 1]) <= 0] = np.nan
        return xy

    def to_image(self, ground) -> np.ndarray:
        g = np.asarray(ground, float).reshape(-1, 2)
        p = np.column_stack([g, np.ones(len(g))]) @ np.linalg.inv(self.H).T
        return p[:, :2] / p[:, 2:3]

    def as_json(self) -> dict:
        return {"mode": self.mode, "homography_image_to_ground": self.H.tolist(), "confidence": self.confidence,
                **self.evidence}


def paper_homography(vp, width: int, height: int, z: float = 1.0, x: float = 0.0, bottom_frac: float = 0.95,
                     upper_frac: float = 0.35, spread: float = 0.8) -> HomographyCamera:
    """The paper's BEV: radial lines from the VP to evenly spaced points on a line near the image bottom; their
    crossings with an upper and a lower horizontal line give a trapezoid, mapped to a rectangle. ``z`` stretches
    depth, ``x`` shifts laterally (the paper's manual values); units are the bottom line's pixels, not metres.
    """
    vx, vy = float(vp[0]), float(vp[1])
    y_low = bottom_frac * height
    y_up = vy + upper_frac * (y_low - vy)  # between the VP and the bottom, inside the lower part of the image
    xs = np.linspace((1 - spread) / 2 * width, (1 + spread) / 2 * width, 5)  # evenly spaced bottom points
    left, right = xs[0], xs[-1]
    t = (y_up - vy) / (y_low - vy)

    def up(xb):
        return vx + t * (xb - vx)  # where the radial line through (xb, y_low) meets the upper line

    src = np.float32([[left, y_low], [right, y_low], [up(right), y_up], [up(left), y_up]])
    span = right - left
    depth = z * span * (y_low - y_up) / max(right - left, 1) * (1 / max(t, 1e-3))
    dst = np.float32([[x, 0], [x + span, 0], [x + span, depth], [x, depth]])
    H = cv2.getPerspectiveTransform(src, dst)
    return HomographyCamera(H.astype(float), "paper", 0.2, width, height,
                            {"z": z, "x": x, "trapezoid_px": src.tolist(), "units": "bottom-line pixels"})


def explicit_homography(width: int, height: int, homography=None, image_points=None,
                        ground_points=None) -> HomographyCamera:
    """A surveyed camera: a 3x3 image->ground homography, or one fitted to >= 4 image/ground point pairs."""
    if homography is not None:
        H = np.asarray(homography, float)
        evidence = {"source": "homography from the manifest"}
    else:
        src, dst = np.float32(image_points), np.float32(ground_points)
        if len(src) < 4:
            raise ValueError(f"need at least 4 image/ground point pairs, got {len(src)}")
        H, _ = cv2.findHomography(src, dst, 0)
        if H is None:
            raise ValueError("the image/ground point pairs are degenerate (collinear?): no homography fits them")
        residual = np.linalg.norm(cv2.perspectiveTransform(src[None], H)[0] - dst, axis=1)
        evidence = {"source": f"{len(src)} surveyed point pairs", "fit_rms_m": float(np.sqrt((residual ** 2).mean()))}
    return HomographyCamera(H, "explicit", 1.0, width, height, evidence)
