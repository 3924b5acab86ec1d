"""The six road-user classes, as small ints inside and strings at the edges."""

from __future__ import annotations

import numpy as np

ROAD_USER_CLASSES: tuple[str, ...] = ("person", "bicycle", "car", "motorcycle", "bus", "truck")
CLASS_ID: dict[str, int] = {name: i for i, name in enumerate(ROAD_USER_CLASSES)}
VEHICLE_CLASS_IDS = np.array([CLASS_ID[c] for c in ("car", "motorcycle", "bus", "truck")])

#: the fastest a road user of each class moves (m/s): a faster ground speed is a wrong calibration or a point
#: beyond where the ground is measured, not a speed. A sprinter peaks near 12 m/s, a racing cyclist near 25;
#: 70 m/s is 250 km/h, far over any UK limit
MAX_SPEED_MPS: dict[str, float] = {"person": 12.0, "bicycle": 25.0, "car": 70.0, "motorcycle": 70.0, "bus": 70.0,
                                   "truck": 70.0}

#: COCO-80 index of each road-user class, in ROAD_USER_CLASSES order.
COCO_INDEX: tuple[int, ...] = (0, 1, 2, 3, 5, 7)

#: JamCam annotation types (CVAT "type" attribute) mapped onto our classes.
ANNOTATION_TYPE_TO_CLASS = {
    "car": "car", "van": "car", "bus": "bus", "truck": "truck",
    "motorbike": "motorcycle", "undefined": "car",
}


def class_factors(factors: dict[str, float] | None) -> np.ndarray:
    """A per-class factor in (0, 1] by class name (e.g. ByteTrack's ``class_score_scale``) as an array indexed
    by class id, 1 for the classes not named; ValueError naming an unknown class or a factor out of range."""
    out = np.ones(len(ROAD_USER_CLASSES))
    for name, factor in (factors or {}).items():
        if name not in CLASS_ID:
            raise ValueError(f"unknown class {name!r}; the classes are {', '.join(ROAD_USER_CLASSES)}")
        if not 0 < factor <= 1:
            raise ValueError(f"{name}: {factor} is not a factor in (0, 1]")
        out[CLASS_ID[name]] = factor
    return out
