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
# # Calibrating a camera by hand (the paper's z / x tool)
# Sliders for z (depth stretch), x (lateral shift) and the heading redraw the same preview as
# `topview calibrate CAMERA --z Z --x X --heading H --preview out.png`; the button saves the values into the manifest
# (comments kept), and every later run uses them.

# %%
import os
from pathlib import Path

import ipywidgets as widgets
import matplotlib.pyplot as plt
from IPython.display import display

from topview.camera.homography import paper_homography
from topview.camera.preview import draw_preview
from topview.io.manifest import load_manifest
from topview.io.manifest_edit import save_camera_overrides
from topview.io.video import camera_id_from_name
from topview.cli.inputs import frame_and_tracks
from topview.vp import estimate

DEMO = Path(os.environ.get("TOPVIEW_DEMO", "../demo_out"))
MANIFEST = DEMO / "data_manifest.yaml"
manifest = load_manifest(MANIFEST)
clip = manifest.clip_paths()[0]
CAMERA = camera_id_from_name(clip)
frame, tracks, motion = frame_and_tracks(str(clip), manifest, None, with_tracks=True)
geometry = estimate(frame, "auto", tracks=tracks, motion=motion)
h, w = frame.shape[:2]
print(CAMERA, "VP", geometry.vp.round(1))


# %%
def preview(z=1.0, x=0.0, heading=0.0):
    camera = paper_homography(geometry.vp, w, h, z=z, x=x)
    draw_preview(frame, camera, tracks, f"{CAMERA}  z {z:.2f}  x {x:.1f}", heading, "BEV units")
    plt.show()


preview()  # what the sliders start from (also drawn when the notebook runs unattended)

# %%
z = widgets.FloatSlider(value=1.0, min=0.2, max=5.0, step=0.05, description="z (depth)")
x = widgets.FloatSlider(value=0.0, min=-200, max=200, step=1, description="x (shift)")
heading = widgets.FloatSlider(value=manifest.camera_table()[CAMERA].heading_deg or 0.0, min=0, max=359, step=1,
                              description="heading")
save = widgets.Button(description="save to manifest")
status = widgets.Label()


def on_save(_):
    save_camera_overrides(MANIFEST, CAMERA, {"mode": "paper", "z": z.value, "x": x.value}, heading.value)
    status.value = f"saved z={z.value}, x={x.value}, heading={heading.value} to {MANIFEST}"


save.on_click(on_save)
display(widgets.interactive(preview, z=z, x=x, heading=heading), widgets.HBox([save, status]))
