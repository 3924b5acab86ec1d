"""A surveyed camera as a pinhole: focal length, height, tilt and roll fitted to image <-> ground point pairs.

A bare homography maps pixels to the ground but has no 3D camera, so explicit mode could only take a road user's
box bottom centre as its ground point; on the synthetic scenes of ``pipelines/evaluate_geometry.py`` that placed
them 0.61 m off within 40 m, worse than the automatic camera. A homography of the ground plane fixes the whole
pinhole camera when the principal point is the image centre and the pixels are square (Zhang's plane
constraints), so surveyed cameras get 3D boxes too. The camera lives in its own BEV frame (origin under it, +y
along its view); :class:`GroundFrame` takes that to the survey's frame, which may be left-handed.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from topview.camera.pinhole import PinholeCamera

#: a survey whose fitted camera reprojects its points worse than this share of the image diagonal (RMS) is not
#: a pinhole over a flat ground (a bent road, a lens, a mistyped point): explicit mode keeps the homography
MAX_REPROJECTION_SHARE = 0.01


@dataclass(frozen=True)
class GroundFrame:
    """survey = ``rotation`` @ bev + ``offset``; ``rotation`` is orthonormal (a reflection for a left-handed
    survey frame)."""

    rotation: np.ndarray
    offset: np.ndarray

    def from_bev(self, xy) -> np.ndarray:
        return np.asarray(xy, float).reshape(-1, 2) @ self.rotation.T + self.offset

    def to_bev(self, xy) -> np.ndarray:
        return (np.asarray(xy, float).reshape(-1, 2) - self.offset) @ self.rotation

    def view_bearing_deg(self) -> float:
        """The direction of the camera's view (BEV +y) in the survey's frame, clockwise from its +y axis (grid
        north for a national-grid survey)."""
        return float(np.degrees(np.arctan2(self.rotation[0, 1], self.rotation[1, 1])) % 360)

    def as_json(self) -> dict:
        return {"rotation": self.rotation.tolist(), "offset_m": self.offset.tolist()}


@dataclass(frozen=True)
class SurveyFit:
    camera: PinholeCamera  # in its own BEV frame
    frame: GroundFrame
    rms_px: float


def _initial_pose(H: np.ndarray, width: int, height: int):
    """Focal length, world->camera rotation and camera centre from a ground->image homography (pixels about the
    image centre), or None where the plane constraints admit no real camera above the ground."""
    C = np.array([[1, 0, -width / 2], [0, 1, -height / 2], [0, 0, 1.0]])
    h1, h2, h3 = (C @ H).T
    # r1.r2 = 0 and |r1| = |r2| for r_i = K^-1 h_i, K = diag(f, f, 1): two linear equations in w = 1/f^2
    a = np.array([h1[0] * h2[0] + h1[1] * h2[1], h1[0] ** 2 + h1[1] ** 2 - h2[0] ** 2 - h2[1] ** 2])
    b = np.array([-h1[2] * h2[2], h2[2] ** 2 - h1[2] ** 2])
    w = float(a @ b / max(a @ a, 1e-300))
    if not w > 0:
        return None
    f = 1 / np.sqrt(w)
    g1, g2, g3 = (np.array([h[0] / f, h[1] / f, h[2]]) for h in (h1, h2, h3))
    scale = 2 / (np.linalg.norm(g1) + np.linalg.norm(g2))
    for sign in (1.0, -1.0):
        r1, r2, t = sign * scale * g1, sign * scale * g2, sign * scale * g3
        u, _, vt = np.linalg.svd(np.column_stack([r1, r2, np.cross(r1, r2)]))
        R = u @ vt
        centre = -R.T @ t
        if centre[2] > 0:
            return f, R, centre
    return None


def _view_rotation(yaw_rad: float) -> np.ndarray:
    """BEV -> survey rotation of a camera whose view has compass-like ``yaw`` in the survey's frame: BEV +y (the
    view) goes to (sin yaw, cos yaw), BEV +x (its right) to (cos yaw, -sin yaw)."""
    return np.array([[np.cos(yaw_rad), np.sin(yaw_rad)], [-np.sin(yaw_rad), np.cos(yaw_rad)]])


def _pinhole(width, height, f, R, centre):
    """The camera in its own BEV frame and the frame's place in the survey's."""
    forward, right = R[2], R[0]
    yaw = np.arctan2(forward[0], forward[1])
    tilt = -np.degrees(np.arcsin(np.clip(forward[2], -1, 1)))
    right0 = np.array([np.cos(yaw), -np.sin(yaw), 0.0])
    down0 = np.cross(forward, right0)
    roll = np.degrees(np.arctan2(right @ down0, right @ right0))
    camera = PinholeCamera(width, height, float(f), float(centre[2]), float(tilt), 0.0, float(roll))
    return camera, GroundFrame(_view_rotation(yaw), centre[:2].copy())


def _project(camera: PinholeCamera, frame: GroundFrame, ground_points) -> np.ndarray:
    """Pixels of survey ground points; inf for those behind the camera."""
    bev = frame.to_bev(ground_points)
    px, depth = camera.project(np.column_stack([bev, np.zeros(len(bev))]))
    px[depth <= 0] = np.inf
    return px


def reprojection_px(camera: PinholeCamera, frame: GroundFrame, image_points, ground_points) -> np.ndarray:
    """How far (pixels) a camera puts each surveyed ground point from its clicked pixel."""
    return np.hypot(*(_project(camera, frame, ground_points) - np.asarray(image_points, float)).T)


def fit_survey(image_points, ground_points, width: int, height: int,
               right_handed: bool = False) -> SurveyFit | None:
    """The pinhole camera of >= 4 image <-> ground point pairs (principal point at the image centre, square
    pixels), refined by least squares on the reprojection error; None where no camera above the ground fits
    (then explicit mode keeps the bare homography). ``right_handed``: the survey's frame is known to be (a map
    grid: x east, y north), so no mirrored fit is tried."""
    from scipy.optimize import least_squares

    image_points, ground_points = np.asarray(image_points, float), np.asarray(ground_points, float)
    best = None
    for mirror in (1.0,) if right_handed else (1.0, -1.0):  # a local frame may be left-handed (x east, y south)
        ground = ground_points * [1.0, mirror]
        origin = ground.mean(axis=0)  # survey coordinates may be national-grid metres: fit about their centre
        ground = ground - origin
        H, _ = cv2.findHomography(ground, image_points, 0)
        start = None if H is None else _initial_pose(H, width, height)
        if start is None:
            continue
        camera, frame = _pinhole(width, height, *start)
        yaw = np.degrees(np.arctan2(frame.rotation[0, 1], frame.rotation[0, 0]))
        x0 = np.array([np.log(camera.focal_px), camera.height_m, camera.tilt_deg, camera.roll_deg, yaw,
                       *frame.offset])

        def build(p):
            cam = PinholeCamera(width, height, float(np.exp(p[0])), float(p[1]), float(p[2]), 0.0, float(p[3]))
            return cam, GroundFrame(_view_rotation(np.radians(p[4])), p[5:7].copy())

        def residuals(p):
            r = (_project(*build(p), ground) - image_points).ravel()
            return np.where(np.isfinite(r), r, 1e6)

        sol = least_squares(residuals, x0, method="lm")  # >= 4 pairs: >= 8 residuals for the 7 parameters
        camera, frame = build(sol.x)
        if camera.height_m <= 0:
            continue
        frame = GroundFrame(np.diag([1.0, mirror]) @ frame.rotation, (frame.offset + origin) * [1.0, mirror])
        rms = float(np.sqrt(np.mean(reprojection_px(camera, frame, image_points, ground_points) ** 2)))
        if best is None or rms < best.rms_px:
            best = SurveyFit(camera, frame, rms)
    if best is None or not best.rms_px <= MAX_REPROJECTION_SHARE * np.hypot(width, height):
        return None
    return best


def odd_point_out(image_points, ground_points, width: int, height: int,
                  right_handed: bool = False) -> tuple[int, float] | None:
    """Where a survey of >= 5 points fits no camera: the one point without which the others fit one (the best
    fitting such camera), and how far, in ground units, that camera puts its pixel from its surveyed ground
    point (inf: above the camera's horizon); None where no single point explains it. A typo, or a point off the
    road's plane (a kerb top, a bridge), is what a surveyor checks first."""
    image_points, ground_points = np.asarray(image_points, float), np.asarray(ground_points, float)
    n = len(image_points)
    best = None
    for i in range(n) if n >= 5 else ():
        keep = np.arange(n) != i
        fit = fit_survey(image_points[keep], ground_points[keep], width, height, right_handed)
        if fit is not None and (best is None or fit.rms_px < best[0].rms_px):
            best = fit, i
    if best is None:
        return None
    fit, i = best
    bev = fit.camera.ground_from_image(image_points[i:i + 1]) - [fit.camera.x_m, 0.0]
    miss = float(np.hypot(*(fit.frame.from_bev(bev)[0] - ground_points[i])))
    return i, miss if np.isfinite(miss) else float("inf")


def survey_points_of_homography(H_image_to_ground, width: int, height: int, n: int = 8):
    """Pixels of a grid over the lower half of the image and their ground points under a surveyed homography
    (image -> ground), for :func:`fit_survey` where the manifest gives the homography itself."""
    H = np.asarray(H_image_to_ground, float)
    px = np.stack(np.meshgrid(np.linspace(0.1, 0.9, n) * width, np.linspace(0.55, 0.95, n) * height), -1)
    px = px.reshape(-1, 2)
    g = np.column_stack([px, np.ones(len(px))]) @ H.T
    keep = g[:, 2] * np.sign(np.median(g[:, 2])) > 1e-9
    return px[keep], g[keep, :2] / g[keep, 2:3]
