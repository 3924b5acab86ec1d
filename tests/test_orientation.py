"""Algorithm 1, branch by branch (a table of cases, each built so exactly one branch applies)."""

import numpy as np
import pytest

from conftest import needs_data

from topview.geometry.orientation import (MOVING_STRAIGHT, SIDE_VIEW, TURNING_LEFT, TURNING_RIGHT,
                                          orientation)

W = 352
BOX = (100.0, 100.0, 160.0, 150.0)  # x1, y1, x2, y2: top edge y = 100, midpoint M = 130


def vertical_through(x):
    return np.array([[x, 200.0], [x, 50.0]])


@pytest.mark.parametrize("vp_x, crossing_x, expected", [
    # VP at the image centre: compare the crossing with M
    (176.0, 110.0, TURNING_LEFT),
    (176.0, 150.0, TURNING_RIGHT),
    (176.0, 130.0, MOVING_STRAIGHT),
    # VP off centre by 20 px: compare with M - |vp_x - w/2| = 110, whichever side the VP is on
    (196.0, 105.0, TURNING_LEFT),
    (196.0, 120.0, TURNING_RIGHT),
    (196.0, 110.0, MOVING_STRAIGHT),
    (156.0, 105.0, TURNING_LEFT),
    (156.0, 115.0, TURNING_RIGHT),
    (156.0, 110.0, MOVING_STRAIGHT),
])
def test_each_branch(vp_x, crossing_x, expected):
    assert orientation(vertical_through(crossing_x), vp_x, W, *BOX) == expected


def test_no_crossing_is_side_view():
    # a trajectory passing beside the box, and one entirely below its top edge
    assert orientation(vertical_through(300.0), 176.0, W, *BOX) == SIDE_VIEW
    assert orientation(np.array([[90.0, 140.0], [170.0, 140.0]]), 176.0, W, *BOX) == SIDE_VIEW
    assert orientation(np.zeros((1, 2)), 176.0, W, *BOX) == SIDE_VIEW


def test_last_crossing_wins():
    # a zig-zag crossing the top edge first left of M, then right of it
    path = np.array([[110.0, 120.0], [110.0, 90.0], [150.0, 90.0], [150.0, 120.0]])
    assert orientation(path, 176.0, W, *BOX) == TURNING_RIGHT
    assert orientation(path[::-1], 176.0, W, *BOX) == TURNING_LEFT


@needs_data
@pytest.mark.parametrize("vp_x", [176.0, 90.0, 300.0])
def test_batched_orientations_equal_the_per_box_algorithm_on_real_tracks(vp_x):
    """The vectorised pass (every box of a track against all its trajectory segments, in blocks) gives exactly
    what Algorithm 1 gives box by box, on the 3,416 annotated boxes of JamCam 03601, whatever the block size."""
    from conftest import GT_03601
    from topview.geometry.orientation import orientations
    from topview.io.mot import read_mot

    gt = read_mot(GT_03601).sort_values(["track_id", "frame"]).reset_index(drop=True)
    centres = np.column_stack([(gt["x1"] + gt["x2"]) / 2, (gt["y1"] + gt["y2"]) / 2])
    boxes = gt[["x1", "y1", "x2", "y2"]].to_numpy(float)
    expected = np.empty(len(gt), dtype=object)
    for idx in gt.groupby("track_id").indices.values():
        for i in idx:
            expected[i] = orientation(centres[idx], vp_x, W, *boxes[i])
    assert len(set(expected)) >= 2  # the clip exercises more than one branch
    for block in (50, 4_000_000):
        got = orientations(gt["track_id"].to_numpy(), centres, boxes, vp_x, W, block=block)
        assert (got == expected).all()
