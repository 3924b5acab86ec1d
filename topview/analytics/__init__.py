"""Analytics on ground positions: clean trajectories, tokens, occupancy grids, proximity contacts.

Every function takes and returns plain DataFrames whose positions are metres in one projected CRS (columns
``t_s, track_id, class, x, y``); GeoDataFrames appear only in :mod:`topview.analytics.tokens` and the writers.
"""

from topview.analytics.clean import CleaningReport, clean_trajectories
from topview.analytics.occupancy import occupancy_grid
from topview.analytics.proximity import ProximityResult, contact_events, hourly_counts, proximity, proximity_pairs

__all__ = ["CleaningReport", "clean_trajectories", "occupancy_grid", "ProximityResult", "contact_events",
           "hourly_counts", "proximity", "proximity_pairs"]
