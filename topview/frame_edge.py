"""Boxes cut by the frame's edge: one test for every stage that must tell a road user's outline from the frame's.

A side within :data:`EDGE_PX` of the frame's edge is the frame's, not the road user's: the VP's trajectory lines,
the camera's size votes and the 3D box fit all leave it out (or treat it as one-sided), and they must agree on
which sides those are.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

#: a box side within this many pixels of the frame's edge is cut by it. On the labelled JamCam clips YOLOX's
#: boxes end 0-2 px from the edge where a vehicle leaves the view; 3 px (which also takes the 54 boxes of 03601
#: that end 3 px from its left edge) lowered the stationary flag's F1 against the annotators from 0.54 to 0.45
EDGE_PX = 2.0

BOX_COLUMNS = ["x1", "y1", "x2", "y2"]


def cut_sides(boxes, width: float, height: float, border_px: float = EDGE_PX) -> np.ndarray:
    """(N, 4) bool: which sides (x1, y1, x2, y2) of each box the frame's edge cuts; ``boxes`` is an (N, 4)
    array or a table with those columns, in the frame's pixels."""
    b = boxes[BOX_COLUMNS].to_numpy(float) if isinstance(boxes, pd.DataFrame) else np.asarray(boxes, float)
    b = b.reshape(-1, 4)
    return np.column_stack([b[:, 0] <= border_px, b[:, 1] <= border_px, b[:, 2] >= width - border_px,
                            b[:, 3] >= height - border_px])


def whole_boxes(tracks: pd.DataFrame, width: float, height: float, border_px: float = EDGE_PX) -> pd.DataFrame:
    """The rows whose box no side of the frame cuts."""
    return tracks[~cut_sides(tracks, width, height, border_px).any(1)]
