"""Algorithm 1, branch by branch (a table of cases, each built so exactly one branch applies)."""

import numpy as np
import pytest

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
