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
# # Vanishing points: estimates against the truth
# On the demo's synthetic clips the road VP is known exactly (`*.truth.json`). Each estimator (lines, CNN, auto) is
# scored by the angle at the image's bottom centre between the rays to the estimated and the true VP (the measure
# `pipelines/evaluate_vp.py` uses), and drawn on the frame.
# `pipelines/evaluate_vp.py` gives the same on BrnoCompSpeed, York Urban and the labelled JamCam clips.

# %%
import json
import os
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from topview.io.video import ClipReader
from topview.vp import estimate
from topview.vp.auto import ray_angle_deg

DEMO = Path(os.environ.get("TOPVIEW_DEMO", "../demo_out"))
rows, frames = [], []
for truth_path in sorted((DEMO / "archive").glob("*/*/*.truth.json")):
    truth = json.loads(truth_path.read_text())
    with ClipReader(truth_path.with_name(truth_path.name.replace(".truth.json", ".mp4"))) as clip:
        frame = next(clip.frames(max_frames=1)).image_bgr
    h, w = frame.shape[:2]
    true_vp = np.asarray(truth["vp_road_px"], float)
    found = {}
    for method in ("lines", "cnn", "auto"):
        g = estimate(frame, method)
        found[method] = g.vp
        rows.append({"camera": truth["geo"]["camera_id"], "method": method,
                     "error_deg": ray_angle_deg(g.vp, true_vp, w, h), "confidence": g.confidence})
    frames.append((truth["geo"]["camera_id"], frame, true_vp, found))
table = pd.DataFrame(rows)
table.pivot(index="camera", columns="method", values="error_deg").round(2)

# %%
fig, axes = plt.subplots(1, len(frames), figsize=(5 * len(frames), 4))
for ax, (cam, frame, true_vp, found) in zip(np.atleast_1d(axes), frames):
    ax.imshow(frame[..., ::-1])
    ax.plot(*true_vp, "w*", ms=14, label="truth")
    for (method, vp), marker in zip(found.items(), ("o", "s", "x")):
        ax.plot(*vp, marker, ms=8, label=method)
    ax.set_xlim(-50, frame.shape[1] + 50)
    ax.set_ylim(frame.shape[0] + 20, -80)
    ax.set_title(cam)
    ax.legend(fontsize=7)
plt.tight_layout()
plt.show()
table.groupby("method")["error_deg"].describe().round(2)
