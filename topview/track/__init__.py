"""Trackers: per-frame Detections -> a Tracks table. Pick one by name with :func:`make_tracker`."""

from __future__ import annotations

from topview.track.base import Tracker

TRACKERS = ("bytetrack", "deepsort")
#: the manifest model DeepSORT's appearance embedder loads
DEEPSORT_EMBEDDER_MODEL = "mobilenet_v2_imagenet"


def make_tracker(name: str, settings=None, models=None, frame_stride: int = 1, **overrides) -> Tracker:
    """A fresh tracker by name; ``settings`` is the manifest's ``tracker`` section (or None for defaults).

    ``frame_stride`` k: it will see every k-th frame (``detector.frame_stride``). A lost track's age is counted in
    updates, so ``max_age_frames`` is divided by k to stay a number of frames."""
    kwargs = settings.model_dump(exclude={"name"}, exclude_none=True) if settings is not None else {}
    kwargs.update(overrides)
    if frame_stride > 1:
        from topview.io.manifest import TrackerSettings

        age = kwargs.get("max_age_frames", TrackerSettings.model_fields["max_age_frames"].default)
        kwargs["max_age_frames"] = max(1, age // frame_stride)
    if name == "bytetrack":
        from topview.track.bytetrack import ByteTracker

        return ByteTracker(**kwargs)
    if name == "deepsort":
        from topview.io.models import resolve_model
        from topview.track.deepsort import DeepSortTracker
        from topview.track.embedder import MobileNetEmbedder

        weights, _ = resolve_model(DEEPSORT_EMBEDDER_MODEL, models=models)
        return DeepSortTracker(MobileNetEmbedder(weights), **kwargs)
    raise ValueError(f"unknown tracker {name!r}; choose one of: {', '.join(TRACKERS)}")


__all__ = ["DEEPSORT_EMBEDDER_MODEL", "TRACKERS", "Tracker", "make_tracker"]
