"""Detectors: frames -> :class:`~topview.types.Detections`. Pick one by name with :func:`make_detector`."""

from topview.detect.base import Detector, make_detector

__all__ = ["Detector", "make_detector"]
