"""Rasterise a :class:`~topview.synth.scene.Scene` with OpenCV: painter's algorithm, 2x supersampled.

Static parts (ground, markings, buildings) are drawn once; road users and lamp posts are depth-sorted every frame
and also written to an id buffer, from which each object's visible 2D box is read.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from topview.synth.geometry3d import BOX_FACES, box_corners, clip_near, face_normals
from topview.synth.scene import Scene

SS = 2  # supersampling factor
LIGHT = np.array([0.4, -0.3, 0.85]) / np.linalg.norm([0.4, -0.3, 0.85])


@dataclass
class FrameRender:
    image_bgr: np.ndarray
    ids: np.ndarray  # (H*SS, W*SS) int32: 0 background, k+1 for agent k, -1 furniture


class Renderer:
    def __init__(self, scene: Scene):
        self.scene = scene
        cam = scene.camera
        self.K = cam.K.copy()
        self.K[:2] *= SS
        self.K[0, 2] = cam.K[0, 2] * SS
        self.K[1, 2] = cam.K[1, 2] * SS
        self.R, self.C = cam.R, cam.center
        self.size = (cam.width * SS, cam.height * SS)
        self.night = scene.weather == "night"
        self.background = self._static()

    # -- projection helpers ---------------------------------------------------------------------------------
    def _poly(self, world: np.ndarray) -> np.ndarray | None:
        cam = clip_near((np.asarray(world, float) - self.C) @ self.R.T)
        if len(cam) < 3:
            return None
        uvw = cam @ self.K.T
        px = uvw[:, :2] / uvw[:, 2:3]
        if (px[:, 0].max() < -50 or px[:, 1].max() < -50 or px[:, 0].min() > self.size[0] + 50
                or px[:, 1].min() > self.size[1] + 50):
            return None
        return np.round(np.clip(px, -1e5, 1e5) * 16).astype(np.int32)  # 4 fractional bits

    def _fill(self, img, world, colour, ids=None, value=0):
        poly = self._poly(world)
        if poly is None:
            return
        cv2.fillPoly(img, [poly], colour, lineType=cv2.LINE_8, shift=4)
        if ids is not None:
            cv2.fillPoly(ids, [poly], int(value), lineType=cv2.LINE_8, shift=4)

    def _shade(self, colour, normal) -> tuple[int, int, int]:
        k = 0.55 + 0.45 * max(0.0, float(normal @ LIGHT))
        return tuple(int(min(255, c * k)) for c in colour)

    def _box(self, img, ids, value, corners, normals, colour):
        for face, n in zip(BOX_FACES, normals):
            centre = corners[list(face)].mean(0)
            if n @ (centre - self.C) >= 0:  # back face
                continue
            self._fill(img, corners[list(face)], self._shade(colour, n), ids, value)

    # -- static background ----------------------------------------------------------------------------------
    def _static(self) -> np.ndarray:
        sc, lay = self.scene, self.scene.layout
        w, h = self.size
        img = np.zeros((h, w, 3), np.uint8)
        sky_top, sky_low = ((60, 30, 20), (90, 60, 50)) if self.night else ((235, 200, 160), (245, 230, 215))
        if sc.weather == "rain":
            sky_top, sky_low = (150, 150, 150), (185, 185, 185)
        t = np.linspace(0, 1, h)[:, None]
        img[:] = (np.array(sky_top) * (1 - t) + np.array(sky_low) * t)[:, None, :].astype(np.uint8)
        L = lay.length
        far = 2000.0
        self._fill(img, [(-far, 0.5, 0), (far, 0.5, 0), (far, far, 0), (-far, far, 0)], (95, 110, 105))
        # pavements, carriageway, cycle lanes, parking strip
        for s in (-1, 1):
            self._fill(img, self._strip(s * lay.edge(s), s * lay.building_line(s), -60, L + 400), (150, 155, 160))
        self._fill(img, self._strip(-lay.edge(-1), lay.edge(1), -60, L + 400), (70, 72, 75))
        if lay.cycle_lane:
            for s in (-1, 1):
                a = s * lay.carriageway
                self._fill(img, self._strip(a, a + s * lay.cycle_lane, -60, L + 400), (60, 70, 150))
        if lay.junction_y is not None:
            jy, hw = lay.junction_y, lay.junction_half_width
            self._fill(img, [(-far, jy - hw, 0), (far, jy - hw, 0), (far, jy + hw, 0), (-far, jy + hw, 0)],
                       (70, 72, 75))
        # markings: edge lines solid, lane lines and centre line dashed, stop line at the junction
        white = (215, 220, 220)
        for s in (-1, 1):
            self._segments(img, s * lay.carriageway, 0.12, -60, L + 400, white, dash=None)
            self._fill(img, self._strip(s * lay.edge(s), s * (lay.edge(s) + 0.25), -60, L + 400), (185, 190, 195))
            for k in range(1, lay.lanes_each_way):
                self._segments(img, s * k * lay.lane_width, 0.1, -60, L + 400, white, dash=(3.0, 6.0))
        self._segments(img, 0.0, 0.12, -60, L + 400, white, dash=(4.0, 5.0))
        if lay.junction_y is not None:
            y = lay.junction_y - lay.junction_half_width - 1.0
            self._fill(img, [(-lay.carriageway, y, 0), (0, y, 0), (0, y + 0.3, 0), (-lay.carriageway, y + 0.3, 0)],
                       white)
        # buildings, far to near
        order = sorted(sc.buildings, key=lambda b: -np.hypot(b.side * lay.building_line(b.side) - self.C[0],
                                                            (b.y0 + b.y1) / 2))
        for b in order:
            self._building(img, b)
        return img

    def _strip(self, xa, xb, y0, y1):
        return [(xa, y0, 0), (xb, y0, 0), (xb, y1, 0), (xa, y1, 0)]

    def _segments(self, img, x, width, y0, y1, colour, dash):
        if dash is None:
            self._fill(img, self._strip(x - width / 2, x + width / 2, y0, y1), colour)
            return
        on, off = dash
        jy, hw = self.scene.layout.junction_y, self.scene.layout.junction_half_width
        for ys in np.arange(y0, y1, on + off):
            if jy is not None and jy - hw - 1 < ys < jy + hw:
                continue
            self._fill(img, self._strip(x - width / 2, x + width / 2, ys, ys + on), colour)

    def _building(self, img, b):
        lay = self.scene.layout
        x_front = b.side * lay.building_line(b.side)
        x_back = x_front + b.side * b.depth
        xa, xb = sorted([x_front, x_back])
        corners = np.array([[xa, b.y0, 0], [xb, b.y0, 0], [xb, b.y1, 0], [xa, b.y1, 0],
                            [xa, b.y0, b.height], [xb, b.y0, b.height], [xb, b.y1, b.height], [xa, b.y1, b.height]])
        faces = {"front": ([0, 3, 7, 4] if b.side > 0 else [1, 2, 6, 5], np.array([-b.side, 0, 0.0])),
                 "near_end": ([0, 1, 5, 4], np.array([0, -1, 0.0])), "far_end": ([2, 3, 7, 6], np.array([0, 1, 0.0])),
                 "top": ([4, 5, 6, 7], np.array([0, 0, 1.0]))}
        colour = tuple(int(c * (0.35 if self.night else 1)) for c in b.colour)
        for name, (idx, n) in faces.items():
            if n @ (corners[idx].mean(0) - self.C) >= 0:
                continue
            self._fill(img, corners[idx], self._shade(colour, n))
            if name == "front":
                self._windows(img, x_front, b)

    def _windows(self, img, x, b):
        rng = np.random.default_rng(int(b.y0 * 1000) & 0xFFFF)
        dark = (60, 50, 45)
        for z in np.arange(1.5, b.height - 1.5, 3.2):
            for y in np.arange(b.y0 + 1.0, b.y1 - 1.5, 2.6):
                lit = self.night and rng.random() < 0.35
                self._fill(img, [(x, y, z), (x, y + 1.3, z), (x, y + 1.3, z + 1.6), (x, y, z + 1.6)],
                           (120, 210, 240) if lit else dark)

    # -- dynamic parts --------------------------------------------------------------------------------------
    def render(self, states: np.ndarray) -> FrameRender:
        """Draw one frame; ``states`` is (A, 3) x, y, heading per agent at this frame."""
        sc = self.scene
        img = self.background.copy()
        ids = np.zeros(img.shape[:2], np.int32)
        items = [(k, states[k]) for k in range(len(sc.agents))] + [(-1 - j, (x, y, 0.0))
                                                                     for j, (x, y) in enumerate(sc.furniture)]
        depth = [((np.array([s[0], s[1], 0.8]) - self.C) @ self.R[2]) for _, s in items]
        lights = []
        for i in np.argsort(depth)[::-1]:
            k, (x, y, heading) = items[i]
            if depth[i] < 0.5:
                continue
            if k < 0:
                self._lamp(img, ids, x, y, lights)
                continue
            self._agent(img, ids, k, x, y, heading, lights)
        if self.night and lights:
            glow = np.zeros_like(img)
            for (px, py), r, colour in lights:
                cv2.circle(glow, (int(px), int(py)), int(r), colour, -1, lineType=cv2.LINE_AA)
            glow = cv2.GaussianBlur(glow, (0, 0), 1.5 * SS)
            img = cv2.add(img, glow)
        return FrameRender(img, ids)

    def _agent(self, img, ids, k, x, y, heading, lights):
        a = self.scene.agents[k]
        L, W, H = a.size
        n = face_normals(heading)
        c = a.colour if not self.night else tuple(int(v * 0.4) for v in a.colour)
        val = k + 1
        if a.kind == "person":
            self._box(img, ids, val, box_corners(x, y, heading, 0.3, 0.45, 1.45), n, c)
            skin = (90, 120, 160) if not self.night else (40, 50, 60)
            self._box(img, ids, val, box_corners(x, y, heading, 0.22, 0.22, 0.27, z0=1.45), n, skin)
        elif a.kind in ("bicycle", "motorcycle"):
            self._box(img, ids, val, box_corners(x, y, heading, L, 0.2 if a.kind == "bicycle" else 0.5, 0.9), n,
                      (40, 40, 40))
            self._box(img, ids, val, box_corners(x, y, heading, 0.45, 0.45, H - 0.9, z0=0.9), n, c)
        elif a.kind in ("car", "van"):
            body = 0.55 if a.kind == "car" else 0.75
            self._box(img, ids, val, box_corners(x, y, heading, L, W, H * body, z0=0.25), n, c)
            self._box(img, ids, val, box_corners(x, y, heading, L, W, 0.25), n, (25, 25, 25))
            if a.kind == "car":
                self._box(img, ids, val, box_corners(x, y, heading, L * 0.5, W * 0.92, H * 0.45 - 0.25,
                                                     z0=0.25 + H * body, forward_offset=-0.2), n, (70, 60, 55))
        elif a.kind == "truck":
            self._box(img, ids, val, box_corners(x, y, heading, L * 0.75, W, H, forward_offset=-L * 0.125), n,
                      (200, 200, 205) if not self.night else (80, 80, 80))
            self._box(img, ids, val, box_corners(x, y, heading, L * 0.22, W, H * 0.8, forward_offset=L * 0.39), n, c)
        else:  # bus
            self._box(img, ids, val, box_corners(x, y, heading, L, W, H), n, c)
            for z in (1.3, 3.0):  # window bands on the sides
                band = box_corners(x, y, heading, L * 0.92, W + 0.02, 0.8, z0=z)
                for face in (2, 3):
                    f = BOX_FACES[face]
                    if n[face] @ (band[list(f)].mean(0) - self.C) < 0:
                        self._fill(img, band[list(f)], (50, 40, 35), ids, val)
        if self.night and a.kind != "person":
            front = np.array([x + np.sin(heading) * L / 2, y + np.cos(heading) * L / 2, 0.7])
            rear = np.array([x - np.sin(heading) * L / 2, y - np.cos(heading) * L / 2, 0.8])
            for p, colour, r in ((front, (200, 240, 255), 0.3), (rear, (40, 40, 230), 0.15)):
                cam = (p - self.C) @ self.R.T
                if cam[2] > 1:
                    uv = self.K @ cam
                    lights.append(((uv[0] / uv[2], uv[1] / uv[2]), min(12 * SS, max(2, r * self.K[0, 0] / cam[2])), colour))

    def _lamp(self, img, ids, x, y, lights):
        n = face_normals(0.0)
        self._box(img, ids, 0, box_corners(x, y, 0.0, 0.15, 0.15, 6.0), n, (90, 90, 95))
        if self.night:
            cam = (np.array([x, y, 6.0]) - self.C) @ self.R.T
            if cam[2] > 1:
                uv = self.K @ cam
                lights.append(((uv[0] / uv[2], uv[1] / uv[2]), min(10 * SS, max(2, 0.35 * self.K[0, 0] / cam[2])),
                               (120, 200, 255)))


def visible_boxes(ids: np.ndarray, n_agents: int) -> tuple[np.ndarray, np.ndarray]:
    """Per agent: visible box xyxy in output pixels (NaN if unseen) and visible pixel count (output scale)."""
    boxes = np.full((n_agents, 4), np.nan)
    counts = np.zeros(n_agents)
    ys, xs = np.nonzero(ids > 0)
    if not len(ys):
        return boxes, counts
    k = ids[ys, xs] - 1
    order = np.argsort(k, kind="stable")
    k, ys, xs = k[order], ys[order], xs[order]
    starts = np.flatnonzero(np.r_[True, k[1:] != k[:-1]])
    agent = k[starts]
    boxes[agent, 0] = np.minimum.reduceat(xs, starts) / SS
    boxes[agent, 1] = np.minimum.reduceat(ys, starts) / SS
    boxes[agent, 2] = (np.maximum.reduceat(xs, starts) + 1) / SS
    boxes[agent, 3] = (np.maximum.reduceat(ys, starts) + 1) / SS
    counts[agent] = np.diff(np.r_[starts, len(k)]) / SS ** 2
    return boxes, counts
