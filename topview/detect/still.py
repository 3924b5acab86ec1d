"""Road users in a single image, as a one-frame Tracks table: a still has no trajectories, but the sizes of the
cars and people in it help set a camera's metric scale."""

from __future__ import annotations

import sys

import numpy as np
import pandas as pd

from topview.classes import ROAD_USER_CLASSES


def road_users_in_still(image_bgr: np.ndarray, manifest) -> pd.DataFrame | None:
    """Boxes the manifest's detector finds with at least the tracker's high score (frame 0, one track each); None
    when the detector replays boxes (those belong to clips) or its model file is missing (a warning says so)."""
    from topview.detect import make_detector
    from topview.io.models import ModelNotFoundError

    if manifest.detector.model.startswith("replay:"):
        return None
    try:
        detector = make_detector(manifest.detector.model, manifest)
    except ModelNotFoundError as err:
        print(f"warning: no road users detected in the still ({err}); lane markings alone set the scale",
              file=sys.stderr)
        return None
    found = detector.detect([image_bgr], [0])
    found = found[found.score >= manifest.tracker.high_score]
    return pd.DataFrame({"frame": 0, "t_s": 0.0, "track_id": np.arange(len(found)),
                         "class": np.asarray(ROAD_USER_CLASSES, dtype=object)[found.class_id],
                         "x1": found.xyxy_px[:, 0], "y1": found.xyxy_px[:, 1], "x2": found.xyxy_px[:, 2],
                         "y2": found.xyxy_px[:, 3], "score": found.score})
