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
# # The city report: exposure by camera and hour
# Reads the merged `london.gpkg` and `contacts_hourly.csv` of a nightly run.

# %%
import os
from pathlib import Path

import geopandas as gpd
import matplotlib.pyplot as plt
import pandas as pd

DEMO = Path(os.environ.get("TOPVIEW_DEMO", "../demo_out"))
day = sorted((DEMO / "report").glob("*/london.gpkg"))[0].parent
cams = gpd.read_file(day / "london.gpkg", layer="cameras")
hourly = pd.read_csv(day / "contacts_hourly.csv", parse_dates=["hour_start_utc"], dtype={"camera_id": str})
# each camera's counts with their range under its stated distance error (the larger of along / across the road)
cams[["camera_id", "name", "people_observed", "people_exposed", "contact_events", "contact_events_low",
      "contact_events_high", "pair_instants", "along_road_rel_error", "across_road_rel_error"]]

# %%
cams["exposed_share"] = cams["people_exposed"] / cams["people_observed"].clip(lower=1)
fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(13, 5))
cams.plot(ax=ax1, column="contact_events", markersize=40 + 20 * cams["contact_events"], cmap="inferno_r",
          legend=True, edgecolor="k")
for _, r in cams.iterrows():
    ax1.annotate(r["camera_id"], (r.geometry.x, r.geometry.y), xytext=(5, 5), textcoords="offset points", fontsize=8)
ax1.set_title("contact events per camera (EPSG:27700)")
ax1.set_aspect("equal")
pivot = hourly.pivot_table(index="hour_start_utc", columns="camera_id", values="contact_events", aggfunc="sum")
pivot.plot.bar(ax=ax2, stacked=True)
ax2.set_ylabel("contact events")
ax2.set_title("by UTC hour")
plt.tight_layout()
plt.show()
cams.sort_values("contact_events", ascending=False)[["camera_id", "contact_events", "contact_events_low",
                                                     "contact_events_high", "exposed_share"]]

# %% [markdown]
# ## Road users by class
# Distinct tracks of each class per camera and UTC hour, after cleaning: a sample of each hour's clips (about 10 s
# each), not a flow count, and a floor where the detector misses road users (`docs/analytics.md`).

# %%
classes = ["people_observed", "cars_observed", "buses_observed", "trucks_observed", "motorcycles_observed",
           "bicycles_observed"]
by_hour = hourly.groupby("hour_start_utc")[classes].sum()
by_hour.plot.bar(stacked=True, figsize=(8, 4), title="road users tracked, all cameras, by UTC hour")
plt.tight_layout()
plt.show()
cams[["camera_id", "name", *classes]]
