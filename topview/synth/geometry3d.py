"""Oriented boxes and polygon clipping for the synthetic renderer (all vectorised over corners)."""

from __future__ import annotations

import numpy as np

#: Corner order of a box: bottom face front-left, front-right, rear-right, rear-left, then the top face alike.
#: "front" is the +heading end, "left" is to the left when facing it.
BOX_FACES = (  # quads with outward winding
    (0, 1, 5, 4),  # front
    (2, 3, 7, 6),  # rear
    (3, 0, 4, 7),  # left
    (1, 2, 6, 5),  # right
    (4, 5, 6, 7),  # top
)
FACE_NORMALS_LOCAL = np.array([[0, 1, 0], [0, -1, 0], [-1, 0, 0], [1, 0, 0], [0, 0, 1]], float)


def box_corners(x: float, y: float, heading: float, length: float, width: float, height: float,
                z0: float = 0.0, forward_offset: float = 0.0) -> np.ndarray:
    """(8, 3) world corners of a box centred at (x, y) on the ground, facing ``heading`` (0 = +Y)."""
    fwd = np.array([np.sin(heading), np.cos(heading)])
    left = np.array([-fwd[1], fwd[0]])
    c = np.array([x, y]) + fwd * forward_offset
    half_l, half_w = length / 2, width / 2
    ground = np.array([c + fwd * half_l + left * half_w, c + fwd * half_l - left * half_w,
                       c - fwd * half_l - left * half_w, c - fwd * half_l + left * half_w])
    bottom = np.column_stack([ground, np.full(4, z0)])
    top = np.column_stack([ground, np.full(4, z0 + height)])
    return np.vstack([bottom, top])


def face_normals(heading: float) -> np.ndarray:
    c, s = np.cos(heading), np.sin(heading)
    # local (right=+x, forward=+y) -> world: forward = (sin h, cos h), right = (cos h, -sin h)
    rot = np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]])
    return FACE_NORMALS_LOCAL @ rot


def clip_near(points_cam: np.ndarray, near: float = 0.2) -> np.ndarray:
    """Sutherland-Hodgman clip of a camera-frame polygon to z >= near."""
    out = []
    n = len(points_cam)
    for i in range(n):
        a, b = points_cam[i], points_cam[(i + 1) % n]
        a_in, b_in = a[2] >= near, b[2] >= near
        if a_in:
            out.append(a)
        if a_in != b_in:
            t = (near - a[2]) / (b[2] - a[2])
            out.append(a + t * (b - a))
    return np.array(out) if out else np.zeros((0, 3))
