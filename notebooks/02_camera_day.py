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
# # A camera's day: occupancy and proximity
# From the camera-day GeoPackage written by the nightly run (`report/<date>/<camera>.gpkg`): where each class spends
# its time, moving or standing, and when people came within 2 m of each other.

# %%
import os
from pathlib import Path

import geopandas as gpd
import matplotlib.pyplot as plt
import pyogrio

DEMO = Path(os.environ.get("TOPVIEW_DEMO", "../demo_out"))
gpkg = sorted(p for p in (DEMO / "report").glob("*/*.gpkg") if p.stem != "london")[0]
print(gpkg, pyogrio.list_layers(gpkg)[:, 0].tolist())
layers = {name: gpd.read_file(gpkg, layer=name) for name in pyogrio.list_layers(gpkg)[:, 0]}
layers["cameras"].drop(columns="geometry").T

# %% [markdown]
# ## Occupancy: dwell seconds per 1 m cell, people and vehicles, moving and stationary

# %%
occ = layers["occupancy"]
area = layers["camera_areas"]
fig, axes = plt.subplots(1, 4, figsize=(16, 5), sharex=True, sharey=True)
for ax, (group, state) in zip(axes, [(("person",), "moving"), (("person",), "stationary"),
                                     (("car", "bus", "truck", "motorcycle"), "moving"),
                                     (("car", "bus", "truck", "motorcycle"), "stationary")]):
    sel = occ[occ["class"].isin(group) & (occ["state"] == state)]
    area.boundary.plot(ax=ax, color="k", lw=0.6)
    if len(sel):
        sel.plot(ax=ax, column="dwell_s", cmap="magma_r", legend=False)
    ax.set_title(f"{'people' if group == ('person',) else 'vehicles'}, {state}: {sel['dwell_s'].sum():.0f} s")
    ax.set_aspect("equal")
plt.tight_layout()
plt.show()
occ.groupby(["class", "state"])[["observations", "dwell_s", "tracks"]].sum()

# %% [markdown]
# ## Contact events (people closer than 2 m) over time and on the ground

# %%
ev = layers["proximity_events"]
fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(13, 4.5))
if len(ev):
    ax1.hlines(range(len(ev)), ev["start_utc"], ev["end_utc"], lw=4)
    ax1.set_xlabel("UTC")
    ax1.set_ylabel("event")
    area.boundary.plot(ax=ax2, color="k", lw=0.6)
    ev.plot(ax=ax2, column="min_distance_m", cmap="Reds_r", legend=True, markersize=30)
    ax2.set_title("closest point of each contact (colour: minimum distance, m)")
plt.tight_layout()
plt.show()
ev[["track_a", "track_b", "start_utc", "duration_s", "min_distance_m"]].head(10)
