"""Several stills of one camera's view (TfL's JamCam images, minutes apart) pooled into one input to calibrate.

A single 352x288 still's camera rests on a few road users and a few short edges: over three stills of one view,
camera 06592's height read 2.8, 9.6 and 10.6 m (``pipelines/evaluate_still_pooling.py``). Pooled, the stills'
per-pixel median is their background, as a clip's is (the traffic, which moves between stills, is removed and
the markings it hid come back), and the road users of every still size the camera together.
"""

from __future__ import annotations

import cv2
import numpy as np
import pandas as pd

from topview.camera.view import background_signature, pooling_problem

#: boxes of one class in consecutive stills that overlap this much (IoU, lined up) are one road user that stayed
SAME_ROAD_USER_IOU = 0.5
#: the largest shift (px) between stills of one view that is lined up: a PTZ preset comes back to within a pixel
#: or two (three of TfL's time series here: 0.9-1.7 px); a larger move is another view
MAX_VIEW_OFFSET_PX = 16


def view_offset(reference: np.ndarray, image: np.ndarray) -> tuple[int, int]:
    """The whole-pixel shift (dx, dy) of ``image``'s scene against ``reference``'s (phase correlation of their
    grey levels). Whole pixels, as a resampled still loses the sharpness the line VPs need: three stills of
    camera 08750 (shifted 1.0 and 1.7 px) have a median in which no road VP is found; lined up to the pixel,
    the road VP comes back (0.6 deg from the first still's)."""
    def grey(a):
        return np.float32(cv2.cvtColor(a, cv2.COLOR_BGR2GRAY) if a.ndim == 3 else a)

    ref = grey(reference)
    (dx, dy), _ = cv2.phaseCorrelate(ref, grey(image), cv2.createHanningWindow(ref.shape[::-1], cv2.CV_32F))
    return int(round(dx)), int(round(dy))


def shifted(image: np.ndarray, dx: int, dy: int) -> np.ndarray:
    """``image`` moved by (-dx, -dy) whole pixels (onto the view it was offset from), its new border repeated."""
    m = np.float32([[1, 0, -dx], [0, 1, -dy]])
    return cv2.warpAffine(image, m, image.shape[1::-1], flags=cv2.INTER_NEAREST, borderMode=cv2.BORDER_REPLICATE)


def line_up(images: list[np.ndarray]) -> tuple[list[int], list[tuple[int, int]], dict[int, str]]:
    """Which of ``images`` can be pooled with the first (its index among them), each one's whole-pixel offset
    from it, and why each of the others cannot (another size, another view, one shifted too far); every image
    compared once."""
    signature = background_signature(images[0])
    kept, offsets, problems = [0], [(0, 0)], {}
    for i, image in enumerate(images[1:], 1):
        problem, offset = _problem_and_offset(images[0], signature, image)
        if problem:
            problems[i] = problem
        else:
            kept.append(i)
            offsets.append(offset)
    return kept, offsets, problems


def _problem_and_offset(reference: np.ndarray, reference_signature: np.ndarray, image: np.ndarray
                        ) -> tuple[str | None, tuple[int, int]]:
    problem = pooling_problem(reference, reference_signature, image, "stills")
    if problem:
        return problem, (0, 0)
    dx, dy = view_offset(reference, image)
    if max(abs(dx), abs(dy)) > MAX_VIEW_OFFSET_PX:
        return (f"the view is {dx:+d}, {dy:+d} px off (more than {MAX_VIEW_OFFSET_PX} px: the camera was turned); "
                "pool only stills of one view"), (dx, dy)
    return None, (dx, dy)


def pool_stills(images: list[np.ndarray], road_users: list[pd.DataFrame | None] | None = None,
                offsets: list[tuple[int, int]] | None = None) -> tuple[np.ndarray, pd.DataFrame | None]:
    """The stills' background (each lined up on the first to the pixel, then their per-pixel median) and their
    road users (one-frame Tracks tables, one per still, or None where a still has none found) moved onto the
    first still's pixels, or None without any (:func:`link_stayers`). ``offsets``: each still's against the first
    where :func:`line_up` measured them already."""
    if offsets is None:
        offsets = [(0, 0)] + [view_offset(images[0], image) for image in images[1:]]
    background = np.median(np.stack([shifted(im, *off) for im, off in zip(images, offsets)]), axis=0)
    tables = [None if t is None else t.assign(x1=t["x1"] - dx, x2=t["x2"] - dx, y1=t["y1"] - dy, y2=t["y2"] - dy)
              for t, (dx, dy) in zip(road_users or [], offsets)]
    return background.astype(np.uint8), link_stayers(tables)


def link_stayers(tables: list[pd.DataFrame | None]) -> pd.DataFrame | None:
    """The stills' road users as one Tracks table, still k as frame k: a box of one class at the place of one in
    the still before (IoU >= :data:`SAME_ROAD_USER_IOU`, matched one to one) keeps its track id, so a car parked
    through three stills is one road user and one vote on the camera's height, as in a clip, not three."""
    from topview.track.matching import assign, iou_matrix

    out, previous, next_id = [], None, 0
    for k, t in enumerate(tables):
        if t is None or t.empty:
            previous = None
            continue
        ids = np.arange(next_id, next_id + len(t))
        next_id += len(t)
        if previous is not None:
            iou = iou_matrix(t[["x1", "y1", "x2", "y2"]].to_numpy(), previous[["x1", "y1", "x2", "y2"]].to_numpy())
            iou[t["class"].to_numpy()[:, None] != previous["class"].to_numpy()[None, :]] = 0.0
            matches, _, _ = assign(1.0 - iou, 1.0 - SAME_ROAD_USER_IOU)
            ids[matches[:, 0]] = previous["track_id"].to_numpy()[matches[:, 1]]
        previous = t.assign(frame=k, track_id=ids)
        out.append(previous)
    return pd.concat(out, ignore_index=True) if out else None
