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
    found = road_users_in_stills([image_bgr], manifest)
    return None if found is None else found[0]


def road_users_in_stills(images_bgr: list[np.ndarray], manifest) -> list[pd.DataFrame] | None:
    """:func:`road_users_in_still` for each of several stills, with one detector run in the manifest's batches
    (a day of one camera's stills is a few hundred)."""
    from topview.detect import make_detector
    from topview.io.models import ModelNotFoundError
    from topview.io.video import batched

    if manifest.detector.model.startswith("replay:"):
        return None
    try:
        detector = make_detector(manifest.detector.model, manifest)
    except ModelNotFoundError as err:
        print(f"warning: no road users detected in the still ({err}); lane markings alone set the scale",
              file=sys.stderr)
        return None
    out = []
    for batch in batched(iter(images_bgr), manifest.detector.batch_size):
        found = detector.detect(batch, list(range(len(batch))))
        found = found[found.score >= manifest.tracker.high_score]
        for k in range(len(batch)):
            one = found[found.frame == k]
            out.append(pd.DataFrame({"frame": 0, "t_s": 0.0, "track_id": np.arange(len(one)),
                                     "class": np.asarray(ROAD_USER_CLASSES, dtype=object)[one.class_id],
                                     "x1": one.xyxy_px[:, 0], "y1": one.xyxy_px[:, 1], "x2": one.xyxy_px[:, 2],
                                     "y2": one.xyxy_px[:, 3], "score": one.score}))
    return out
