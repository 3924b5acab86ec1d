"""Vanishing point and horizon estimators: ``cnn`` (the paper's regressor), ``lines``, ``tracks`` (box
trajectories), ``motion`` (features followed on the vehicles) and ``auto``.

Each returns a :class:`~topview.vp.types.SceneGeometry` in pixels of its input.
"""

from __future__ import annotations

from topview.vp.types import SceneGeometry

METHODS = ("cnn", "lines", "tracks", "motion", "auto")


def estimate(image_bgr, method: str = "auto", tracks=None, cnn=None, mask=None, looks_down: bool = True,
             lens=None, motion=None) -> SceneGeometry:
    """One entry point for every method; ``tracks`` is a Tracks table of the same camera (for tracks / auto);
    ``motion`` its feature tracks (:meth:`topview.vp.motion.FeatureTracer.points`; for motion / auto);
    ``looks_down`` (lines / auto): the camera looks down at the ground, as street cameras do (False for handheld
    photographs); ``lens`` (lines / tracks / auto): a distorted view's lens (e.g.
    :class:`topview.camera.lens.DivisionLens`): the tracks are on its undistorted canvas and so is the result."""
    h, w = image_bgr.shape[:2] if lens is None else lens.canvas_size[::-1]
    if method == "lines":
        from topview.vp.lines import estimate_lines

        return estimate_lines(image_bgr, mask=mask, looks_down=looks_down, lens=lens)
    if method == "tracks":
        from topview.vp.tracks import estimate_tracks
        from topview.vp.types import no_evidence

        if tracks is None or not len(tracks):
            return no_evidence(w, h, "tracks", "no tracks given")
        return estimate_tracks(tracks, w, h)
    if method == "motion":
        from topview.vp.motion import motion_vp

        return motion_vp(motion, w, h, tracks)
    if method == "cnn":
        from topview.vp.cnn import CnnVP

        return (cnn or CnnVP()).estimate(image_bgr)
    if method == "auto":
        from topview.vp.auto import estimate_auto
        from topview.vp.cnn import WEIGHTS, CnnVP

        if cnn is None and WEIGHTS.exists():
            cnn = CnnVP  # constructed only if auto needs it
        return estimate_auto(image_bgr, tracks=tracks, cnn=cnn, mask=mask, looks_down=looks_down, lens=lens,
                             motion=motion)
    raise ValueError(f"unknown VP method {method!r}; choose one of: {', '.join(METHODS)}")


__all__ = ["METHODS", "SceneGeometry", "estimate"]
