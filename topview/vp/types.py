"""What every VP estimator returns."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class SceneGeometry:
    """Road-direction vanishing point and horizon, in pixels of the input image.

    ``horizon`` is ``(a, b, c)`` with ``a*x + b*y + c = 0`` and ``a^2 + b^2 = 1``; ``confidence`` is in [0, 1]
    (0: no evidence). ``extra`` holds method-specific evidence (other VPs, zenith, inlier counts).
    """

    vp: np.ndarray
    horizon: np.ndarray
    method: str
    confidence: float
    extra: dict = field(default_factory=dict)

    def as_json(self) -> dict:
        return {"vp": [float(v) for v in self.vp], "horizon": [float(v) for v in self.horizon],
                "method": self.method, "confidence": float(self.confidence)}


def normalise_line(line) -> np.ndarray:
    line = np.asarray(line, dtype=float)
    n = np.hypot(line[0], line[1])
    if n == 0:
        raise ValueError(f"degenerate line {line}")
    line = line / n
    return line if line[1] >= 0 else -line


def horizontal_line_through(point) -> np.ndarray:
    """The horizon assumed level (no roll) through a point: y = point_y."""
    return np.array([0.0, 1.0, -float(point[1])])


def no_evidence(width: int, height: int, method: str, reason: str) -> SceneGeometry:
    """A geometry that says "nothing found": image-centre VP, mid-row horizon, zero confidence."""
    return SceneGeometry(np.array([width / 2, height / 2]), np.array([0.0, 1.0, -height / 2]), method, 0.0,
                         {"reason": reason})


def ray_angle_deg(a, b, width: int, height: int) -> float:
    """Angle at the image's bottom centre between the rays to two image points (the field's VP error)."""
    base = np.array([width / 2, height])
    u, v = np.asarray(a, float) - base, np.asarray(b, float) - base
    cos = u @ v / max(np.linalg.norm(u) * np.linalg.norm(v), 1e-12)
    return float(np.degrees(np.arccos(np.clip(cos, -1, 1))))


#: a VP this many image sizes from the centre is a direction, not a position: its lines are nearly parallel, so a
#: small angular error moves it a long way (see estimate_auto and pick_vp2)
FAR_VP_SIZES = 4.0


def is_far_vp(vp, width: int, height: int) -> bool:
    return bool(np.hypot(vp[0] - width / 2, vp[1] - height / 2) > FAR_VP_SIZES * max(width, height))
