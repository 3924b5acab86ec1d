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
# its time, moving or standing, and when people came within 2 m of each other. A camera without a heading (TfL
# publishes none) has its contacts counted in its own bird's-eye metres but nothing on the map: this notebook takes
# a camera that is on the map where there is one.

# %%
import os
from pathlib import Path

import geopandas as gpd
import matplotlib.pyplot as plt
import pyogrio


def on_map(path):
    cams = pyogrio.read_dataframe(path, layer="cameras", read_geometry=False)
    return "on_map" not in cams or bool(cams["on_map"].iloc[0])


DEMO = Path(os.environ.get("TOPVIEW_DEMO", "../demo_out"))
gpkgs = sorted(p for p in (DEMO / "report").glob("*/*.gpkg") if p.stem != "london")
gpkg = next((p for p in gpkgs if on_map(p)), gpkgs[0])
mapped = on_map(gpkg)
print(gpkg, pyogrio.list_layers(gpkg)[:, 0].tolist(), "" if mapped else
      "(no camera of this day is on the map: set heading_deg in the manifest; contacts below in BEV metres)")
layers = {name: gpd.read_file(gpkg, layer=name) for name in pyogrio.list_layers(gpkg)[:, 0]}
layers["cameras"].drop(columns="geometry").T

# %% [markdown]
# ## Occupancy: dwell seconds per 1 m cell, people and vehicles, moving and stationary

# %%
occ = layers["occupancy"]
area = layers["camera_areas"]
if len(occ):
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
    summary = occ.groupby(["class", "state"])[["observations", "dwell_s", "tracks"]].sum()
else:
    summary = "no occupancy grid: the camera is not on the map (no heading)"
summary

# %% [markdown]
# ## Contact events (people closer than 2 m) over time and on the ground

# %%
ev = layers["proximity_events"]
fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(13, 4.5))
if len(ev):
    ax1.hlines(range(len(ev)), ev["start_utc"], ev["end_utc"], lw=4)
    ax1.set_xlabel("UTC")
    ax1.set_ylabel("event")
    if mapped:
        area.boundary.plot(ax=ax2, color="k", lw=0.6)
        ev.plot(ax=ax2, column="min_distance_m", cmap="Reds_r", legend=True, markersize=30)
        ax2.set_title("closest point of each contact (colour: minimum distance, m)")
    else:  # in the camera's own BEV: x to its right, y along its view on the ground
        sc = ax2.scatter(ev["bev_mid_x_m"], ev["bev_mid_y_m"], c=ev["min_distance_m"], cmap="Reds_r", s=30)
        fig.colorbar(sc, ax=ax2, label="minimum distance (m)")
        ax2.set_xlabel("BEV x (m)")
        ax2.set_ylabel("BEV y (m)")
        ax2.set_title("closest point of each contact, in the camera's BEV")
        ax2.set_aspect("equal")
plt.tight_layout()
plt.show()
ev[["track_a", "track_b", "start_utc", "duration_s", "min_distance_m"]].head(10)
