"""Camera models: a pinhole camera over a flat ground plane (and, as geometry lands, paper / metric / explicit)."""

from topview.camera.pinhole import PinholeCamera

__all__ = ["PinholeCamera"]
