"""A pinhole camera above a flat ground plane: projection, vanishing points, horizon, ground back-projection.

World frame (metres): Z up, the ground is Z = 0, the camera stands at ``(x_m, 0, height_m)``. Its view direction has
compass-like ``yaw_deg`` from the world +Y axis (positive turns toward +X), is pitched down by ``tilt_deg`` and rolled
by ``roll_deg`` about itself. Image: x right, y down, origin top-left (OpenCV).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True)
class PinholeCamera:
    width: int
    height: int
    focal_px: float
    height_m: float
    tilt_deg: float
    yaw_deg: float = 0.0
    roll_deg: float = 0.0
    x_m: float = 0.0
    cx: float | None = None
    cy: float | None = None

    # -- intrinsics / extrinsics ------------------------------------------------------------------------------
    @property
    def K(self) -> np.ndarray:
        cx = self.width / 2 if self.cx is None else self.cx
        cy = self.height / 2 if self.cy is None else self.cy
        return np.array([[self.focal_px, 0, cx], [0, self.focal_px, cy], [0, 0, 1.0]])

    @property
    def center(self) -> np.ndarray:
        return np.array([self.x_m, 0.0, self.height_m])

    @property
    def R(self) -> np.ndarray:
        """World -> camera rotation; rows are the camera's right, down and forward axes in world coordinates."""
        yaw, tilt, roll = np.radians([self.yaw_deg, self.tilt_deg, self.roll_deg])
        forward = np.array([np.sin(yaw) * np.cos(tilt), np.cos(yaw) * np.cos(tilt), -np.sin(tilt)])
        right0 = np.array([np.cos(yaw), -np.sin(yaw), 0.0])
        down0 = np.cross(forward, right0)
        right = np.cos(roll) * right0 + np.sin(roll) * down0
        down = -np.sin(roll) * right0 + np.cos(roll) * down0
        return np.stack([right, down, forward])

    @property
    def P(self) -> np.ndarray:
        """3x4 projection matrix."""
        return self.K @ np.column_stack([self.R, -self.R @ self.center])

    # -- projection ---------------------------------------------------------------------------------------------
    def to_camera(self, points_world: np.ndarray) -> np.ndarray:
        return (np.asarray(points_world, dtype=float).reshape(-1, 3) - self.center) @ self.R.T

    def project(self, points_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates (N, 2) and depth along the view axis (N,) of world points (N, 3)."""
        cam = self.to_camera(points_world)
        depth = cam[:, 2]
        uvw = cam @ self.K.T
        with np.errstate(divide="ignore", invalid="ignore"):
            px = uvw[:, :2] / uvw[:, 2:3]
        return px, depth

    def vanishing_point(self, direction_world) -> np.ndarray:
        """Image of the point at infinity along a world direction (homogeneous-safe: may be far off-image)."""
        v = self.K @ self.R @ np.asarray(direction_world, dtype=float)
        return v[:2] / v[2]

    def horizon(self) -> np.ndarray:
        """The ground plane's vanishing line ``a*x + b*y + c = 0`` with ``a^2 + b^2 = 1`` and b > 0."""
        line = np.linalg.inv(self.K).T @ self.R @ np.array([0.0, 0.0, 1.0])
        line = line / np.hypot(line[0], line[1])
        return line if line[1] > 0 else -line

    def image_from_ground(self) -> np.ndarray:
        """3x3 homography from ground (X, Y) metres to pixels."""
        P = self.P
        return P[:, [0, 1, 3]]

    def ground_from_image(self, px: np.ndarray) -> np.ndarray:
        """Ground-plane (X, Y) metres of pixels (N, 2); NaN for pixels at or above the horizon."""
        px = np.asarray(px, dtype=float).reshape(-1, 2)
        H = np.linalg.inv(self.image_from_ground())
        g = np.column_stack([px, np.ones(len(px))]) @ H.T
        with np.errstate(divide="ignore", invalid="ignore"):
            xy = g[:, :2] / g[:, 2:3]
        # a pixel above the horizon back-projects behind the camera
        ray = (np.column_stack([px, np.ones(len(px))]) @ np.linalg.inv(self.K).T) @ self.R
        xy[ray[:, 2] >= 0] = np.nan
        return xy

    def as_dict(self) -> dict:
        return {**asdict(self), "K": self.K.tolist(), "R": self.R.tolist(), "center_m": self.center.tolist()}
