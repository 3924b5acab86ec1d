# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # One clip, stage by stage
# A frame with the vanishing point, the horizon, the 2D and 3D boxes; the bird's-eye view of the tracks in metres;
# the same tracks on the British National Grid. Runs on the `make demo` outputs (set `TOPVIEW_DEMO` to use another
# nightly output folder).

# %%
import json
import os
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from topview.io.video import ClipReader

DEMO = Path(os.environ.get("TOPVIEW_DEMO", "../demo_out"))
run = sorted((DEMO / "runs").glob("*/*/run.json"))[0].parent
meta = json.loads((run / "run.json").read_text())
calibration = json.loads((run / "calibration.json").read_text())
tracks = pd.read_parquet(run / "tracks.parquet")
print(meta["clip"], "|", meta["frames"], "frames |", tracks["track_id"].nunique(), "tracks")
print({k: calibration.get(k) for k in ("mode", "focal_px", "camera_height_m", "tilt_deg", "scale_source")})

# %% [markdown]
# ## The frame: VP, horizon, 2D boxes and 3D wireframes

# %%
FRAME = min(40, meta["frames"] - 1)
with ClipReader(meta["clip"]) as clip:
    image = next(f.image_bgr for f in clip.frames(max_frames=FRAME + 1) if f.index == FRAME)
h, w = image.shape[:2]
fig, ax = plt.subplots(figsize=(8, 6.5))
ax.imshow(image[..., ::-1])
a, b, c = calibration["scene"]["horizon"]
ax.plot([0, w], [-c / b, -(a * w + c) / b], "m-", lw=1, label="horizon")
ax.plot(*calibration["scene"]["vp"], "m*", ms=14, label="road VP")
now = tracks[tracks["frame"] == FRAME]
for _, r in now.iterrows():
    ax.add_patch(plt.Rectangle((r.x1, r.y1), r.x2 - r.x1, r.y2 - r.y1, fill=False, color="cyan", lw=0.8))
    c8 = np.asarray(r.corners_px).reshape(8, 2)
    if np.isfinite(c8).all():
        path = c8[[0, 1, 2, 3, 0, 4, 5, 1, 5, 6, 2, 6, 7, 3, 7, 4]]
        ax.plot(path[:, 0], path[:, 1], color="yellow", lw=0.7)
ax.set_xlim(0, w)
ax.set_ylim(h, 0)
ax.legend(loc="lower right")
ax.set_title(f"frame {FRAME}: {len(now)} road users")
plt.show()

# %% [markdown]
# ## The bird's-eye view (metres, origin under the camera, y along the view)

# %%
fig, ax = plt.subplots(figsize=(6, 7))
for cls, g in tracks.groupby("class"):
    ax.scatter(g["x_m"], g["y_m"], s=1, label=cls)
ax.plot(0, 0, "k^", ms=10)
ax.set_aspect("equal")
ax.set_xlim(-30, 30)
ax.set_ylim(-2, 90)
ax.grid(alpha=0.3)
ax.legend(markerscale=8)
ax.set_xlabel("x (m)")
ax.set_ylabel("y (m)")
plt.show()

# %% [markdown]
# ## On the national grid (EPSG:27700), with speeds

# %%
geo = tracks.dropna(subset=["easting"])
fig, ax = plt.subplots(figsize=(7, 7))
sc = ax.scatter(geo["easting"], geo["northing"], c=geo["speed_mps"], s=2, cmap="viridis", vmax=15)
fig.colorbar(sc, label="speed (m/s)")
ax.set_aspect("equal")
ax.set_xlabel("easting (m)")
ax.set_ylabel("northing (m)")
if geo.empty:  # TfL publishes no headings: without heading_deg in the manifest a clip has BEV metres only
    ax.set_title("not on the map: the camera has no heading_deg (BEV metres above)")
plt.show()
(geo if len(geo) else tracks).groupby("class")[["speed_mps"]].describe().round(2)
