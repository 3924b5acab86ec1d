"""The calibration preview: the frame with the ground grid the camera model implies, beside the BEV of the tracks.

The paper's manual tool in two values: ``z`` stretches depth, ``x`` shifts sideways (paper mode), and a heading
turns the BEV onto the map. The same functions back ``topview calibrate`` and the notebook's sliders.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from topview.outputs.atomic import atomic_path


def _nice(v: float) -> float:
    base = 10 ** np.floor(np.log10(max(v, 1e-9)))
    return float(min((m * base for m in (1, 2, 5, 10)), key=lambda s: abs(s - v)))


def ground_extent(camera, width: int, height: int) -> tuple[float, float, float, float, float]:
    """(x0, x1, y0, y1, step) of the ground seen in the lower 60% of the image, in the camera's BEV units (metres,
    or the paper mode's arbitrary units), with a round grid step."""
    u, v = np.meshgrid(np.linspace(0, width, 25), np.linspace(0.4 * height, height, 15))
    g = np.asarray(camera.to_ground(np.column_stack([u.ravel(), v.ravel()])), float)
    g = g[np.isfinite(g).all(1)]
    if len(g) < 4:
        return -20.0, 20.0, 0.0, 80.0, 5.0
    x0, x1 = np.percentile(g[:, 0], [2, 98])
    y0, y1 = np.percentile(g[:, 1], [2, 98])
    if not (y1 > 0 and x1 > x0):  # a camera model that puts the ground behind the camera: show the default grid
        return -20.0, 20.0, 0.0, 80.0, 5.0
    step = _nice(max(x1 - x0, y1 - y0) / 8)
    return x0, x1, min(y0, 0.0), y1, step


def ground_grid(x0: float, x1: float, y0: float, y1: float, step: float) -> list[np.ndarray]:
    """Grid lines on the ground aligned to ``step``, each a (K, 2) polyline sampled densely (perspective bends them)."""
    t = np.linspace(0, 1, 60)
    xs = np.arange(np.floor(x0 / step) * step, x1 + 1e-9, step)
    ys = np.arange(max(np.floor(y0 / step), 0) * step, y1 + 1e-9, step)
    if len(xs) < 2 or len(ys) < 2:
        return []
    lines = [np.column_stack([np.full_like(t, x), ys[0] + t * (ys[-1] - ys[0])]) for x in xs]
    lines += [np.column_stack([xs[0] + t * (xs[-1] - xs[0]), np.full_like(t, y)]) for y in ys]
    return lines


def draw_preview(frame_bgr: np.ndarray, camera, tracks: pd.DataFrame | None, title: str = "",
                 heading_deg: float | None = None, units: str = "m", out: Path | str | None = None,
                 camera_lonlat: tuple[float, float] | None = None):
    """A matplotlib figure (saved to ``out`` when given): left the frame with the projected ground grid and the
    tracks' foot points, middle the BEV of the tracks on the same grid with the camera and its heading, and (with
    ``camera_lonlat`` and a heading) right the tracks turned onto the national grid, north up, to line up by eye
    with the street's direction."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    h, w = frame_bgr.shape[:2]
    if getattr(camera, "ground_frame", None) is not None:  # a surveyed camera: its BEV, which the heading turns
        import dataclasses

        camera = dataclasses.replace(camera, ground_frame=None)
    on_map = camera_lonlat is not None and heading_deg is not None
    fig, axes = plt.subplots(1, 3 if on_map else 2, figsize=(17 if on_map else 12, 5.2), dpi=100,
                             gridspec_kw={"width_ratios": [1.25, 1, 1] if on_map else [1.25, 1]})
    ax_img, ax_bev = axes[0], axes[1]
    ax_img.imshow(frame_bgr[..., ::-1])
    x0, x1, y0, y1, step = ground_extent(camera, w, h)
    grid = ground_grid(x0, x1, y0, y1, step)
    for line in grid:
        px = camera.to_image(line)
        ok = np.isfinite(px).all(1) & (px[:, 0] > -w) & (px[:, 0] < 2 * w) & (px[:, 1] > -h) & (px[:, 1] < 2 * h)
        ax_img.plot(px[ok, 0], px[ok, 1], color="yellow", lw=0.6, alpha=0.8)
    ax_img.set_xlim(0, w)
    ax_img.set_ylim(h, 0)
    ax_img.set_title(f"frame with the model's ground grid ({step:g} {units})", fontsize=10)
    ax_img.axis("off")
    if tracks is not None and len(tracks):
        foot = np.column_stack([((tracks["x1"] + tracks["x2"]) / 2).to_numpy(), tracks["y2"].to_numpy()])
        ax_img.scatter(foot[:, 0], foot[:, 1], s=2, c="cyan")
        g = camera.to_ground(foot)
        ok = np.isfinite(g).all(1)
        for cls, colour in (("person", "red"), ("car", "tab:blue"), ("bus", "green"), ("truck", "orange")):
            sel = ok & (tracks["class"].to_numpy() == cls)
            ax_bev.scatter(g[sel, 0], g[sel, 1], s=3, c=colour, label=cls)
    for line in grid:
        ax_bev.plot(line[:, 0], line[:, 1], color="0.85", lw=0.5, zorder=0)
    ax_bev.plot([0], [0], marker="^", color="k", ms=10)
    if heading_deg is not None:
        ax_bev.annotate(f"view {heading_deg:.0f}° from north", (0, 0), xytext=(8, 8), textcoords="offset points",
                        fontsize=8)
    pad = 0.05 * max(x1 - x0, y1 - y0)
    ax_bev.set_xlim(min(x0, 0) - pad, max(x1, 0) + pad)
    ax_bev.set_ylim(min(y0, 0) - pad, y1 + pad)
    ax_bev.set_aspect("equal")
    ax_bev.set_xlabel(f"x ({units}, right)")
    ax_bev.set_ylabel(f"y ({units}, along the view)")
    ax_bev.set_title("bird's-eye view of the clip's tracks", fontsize=10)
    if tracks is not None and len(tracks):
        ax_bev.legend(fontsize=7, loc="upper right", markerscale=3)
    if on_map:
        from topview.geo.transform import bev_to_bng, lonlat_to_bng

        ax_map = axes[2]
        e0, n0 = lonlat_to_bng(*camera_lonlat)
        if tracks is not None and len(tracks):
            ge, gn = bev_to_bng(g[ok, 0], g[ok, 1], camera_lonlat[0], camera_lonlat[1], heading_deg)
            ax_map.scatter(ge - e0, gn - n0, s=2, c="tab:blue")
        view = np.radians(heading_deg)
        reach = 0.5 * max(x1 - x0, y1 - y0)
        ax_map.annotate("", xy=(reach * np.sin(view), reach * np.cos(view)), xytext=(0, 0),
                        arrowprops=dict(arrowstyle="->", color="k"))
        ax_map.plot([0], [0], "k^", ms=9)
        ax_map.set_aspect("equal")
        ax_map.grid(alpha=0.3)
        ax_map.set_xlabel(f"easting − camera ({units})")
        ax_map.set_ylabel(f"northing − camera ({units})")
        ax_map.set_title(f"on the national grid, north up (heading {heading_deg:.0f}°)", fontsize=10)
    fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    if out is not None:
        with atomic_path(out) as tmp:
            fig.savefig(tmp, format="png")
        plt.close(fig)
    return fig
