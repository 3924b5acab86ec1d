"""What the commands read: the manifest (or its defaults), a still or a clip's background, its tracks."""

from __future__ import annotations

import argparse
import logging
import sys
from functools import lru_cache
from pathlib import Path

log = logging.getLogger("topview")


def load_manifest_or_default(path: Path):
    """The manifest; the built-in defaults when the default ./data_manifest.yaml is absent."""
    from topview.io.manifest import load_manifest, parse_manifest

    if not path.exists() and path == Path("data_manifest.yaml"):
        log.warning("no ./data_manifest.yaml; using built-in defaults (no cameras known)")
        return parse_manifest({})
    return said_camera_problems(load_manifest(path, skip_bad_cameras=True))


def said_camera_problems(manifest):
    """The manifest, after logging each camera entry it left out (``camera_problems``) as an error."""
    for _, problem in manifest.camera_problems:
        log.error("%s: %s; that entry is left out and its camera's clips run on TfL's metadata alone",
                  manifest.source, problem)
    return manifest


def unwritable(folder: Path, create: bool = True) -> str | None:
    """Why outputs cannot be written under ``folder`` (a file in the way, a read-only disk, no permission), or
    None: asked once before any work, so a wrong --out is one clear error, not a traceback after the first clip.
    ``create=False`` (a dry run) creates nothing: it asks the nearest folder that exists."""
    import os
    import tempfile

    if not create:
        existing = next(p for p in (Path(folder), *Path(folder).parents) if p.exists() or p == p.parent)
        if not existing.is_dir():
            return f"cannot write outputs under {folder}: {existing} is not a folder"
        if not os.access(existing, os.W_OK | os.X_OK):
            return f"cannot write outputs under {folder}: {existing} is not writable"
        return None
    try:
        Path(folder).mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as err:
        return f"cannot write outputs under {folder}: {err.strerror or err}"
    return None


def manifest_or_none(path: Path):
    """:func:`load_manifest_or_default`, or None after printing why the manifest is unusable."""
    from topview.io.manifest import ManifestError

    try:
        return load_manifest_or_default(path)
    except ManifestError as err:
        print(f"error: {err}", file=sys.stderr)
        return None


def frame_and_tracks(path: str, manifest, max_frames: int | None, with_tracks: bool, detect_still: bool = False,
                      with_motion: bool = True):
    """A still or a clip's median background (the scene without its traffic and noise, as the pipeline
    calibrates on), and (for clips, when asked) its ByteTrack tracks and, with ``with_motion``, the features
    followed on its vehicles (:class:`~topview.vp.motion.FeatureTracer`), else None. For a still: no motion,
    and no tracks, or with ``detect_still`` its detected road users as one-frame tracks (their sizes help set a
    camera's scale)."""
    from topview.io.images import read_image
    from topview.io.video import STILL_SUFFIXES, ClipReader

    if Path(path).suffix.lower() in STILL_SUFFIXES:
        image = read_image(path, allow_greyscale=True)
        if not (with_tracks and detect_still):
            return image, None, None
        from topview.detect.still import road_users_in_still

        return image, road_users_in_still(image, manifest), None
    frame = clip_background_once(path).copy()
    steady = steady_view_once(path)
    if not with_tracks:
        return frame, None, None
    from topview.detect import make_detector
    from topview.detect.replay import for_clip as replay_for_clip
    from topview.pipeline import detect_and_track
    from topview.track import make_tracker
    from topview.vp.motion import FeatureTracer

    tracer = FeatureTracer() if with_motion else None
    with ClipReader(path) as reader:
        detector = make_detector(replay_for_clip(manifest.detector.model, path), manifest)
        tracks, _, _ = detect_and_track(reader, detector, make_tracker("bytetrack", manifest.tracker),
                                        max_frames=max_frames, tracer=tracer)
    motion = tracer.points() if tracer is not None else None
    if steady.interrupted:  # only the calibrated view's road users
        from topview.camera.steady import rows_in_view

        tracks, motion = rows_in_view(tracks, steady.spans), rows_in_view(motion, steady.spans)
    return frame, tracks, motion


@lru_cache(maxsize=16)
def steady_view_once(path: str):
    """Where a clip's camera held still longest (:mod:`topview.camera.steady`), said on stderr where it moved;
    a clip that held no view long enough is refused."""
    from topview.camera.steady import MIN_STEADY_S, steady_view

    steady = steady_view(path)
    if steady.interrupted:
        print(f"warning: {steady.warning(Path(path).name)}", file=sys.stderr)
        if not steady.usable:
            raise ValueError(f"{path}: no view held for {MIN_STEADY_S:g} s (the camera moved, or showed none): "
                             "nothing to calibrate")
    return steady


@lru_cache(maxsize=16)
def clip_background_once(path: str):
    """A clip's median background, decoded once per command: it is calibrated on, and its signature is what
    pooling checks and --save stores. Where the camera moved during the clip, its longest steady view's."""
    from topview.camera.view import clip_background

    steady = steady_view_once(path)
    return steady.background if steady.interrupted else clip_background(path)


def frame_and_pooled_tracks(args, manifest, with_tracks: bool, detect_still: bool = False,
                             with_motion: bool = True):
    """The first input's frame (a clip's median background), the tracks and feature tracks of it and of every
    ``--pool`` clip (one camera), ids kept apart, or, for a still, of the ``--pool`` stills
    (:func:`pooled_stills`); and ``{path: why}`` of the pooled inputs left out. A pooled input that is unreadable,
    of another kind (a still among clips), size or view is left out with a warning naming it, not the whole
    command: an archive folder of a pan-tilt-zoom camera holds several views (the caller says which,
    :func:`left_out_warnings`)."""
    from topview.io.video import STILL_SUFFIXES

    pool = getattr(args, "pool", None) or []
    if Path(args.input).suffix.lower() in STILL_SUFFIXES:
        if not pool:
            return (*frame_and_tracks(args.input, manifest, args.max_frames, with_tracks=with_tracks,
                                      detect_still=detect_still, with_motion=with_motion), {})
        return pooled_stills([args.input, *pool], manifest, with_tracks and detect_still)
    skipped = {p: "a still among clips; pool clips with clips and stills with stills"
               for p in pool if Path(p).suffix.lower() in STILL_SUFFIXES}
    frame, tracks, motion = frame_and_tracks(args.input, manifest, args.max_frames, with_tracks=with_tracks,
                                              detect_still=detect_still, with_motion=with_motion)
    if not pool or not with_tracks:  # (a clip's VP from its lines or the CNN: only its own background counts)
        return frame, tracks, motion, {}
    from topview.camera.view import background_signature, pooling_problem
    from topview.io.video import ClipError
    from topview.vp.motion import pool_motion
    from topview.vp.tracks import pool_tracks

    tables = [] if tracks is None else [tracks]
    motions = [] if tracks is None else [motion]
    reference = background_signature(frame)  # the input's, compared with each pooled clip's once
    for clip in (p for p in pool if p not in skipped):
        try:
            other = clip_background_once(str(clip))
        except (ClipError, ValueError, OSError) as err:
            skipped[clip] = str(err)
            continue
        if problem := pooling_problem(frame, reference, other, "clips"):
            skipped[clip] = f"against {args.input}: {problem}"
            continue
        _, more, more_motion = frame_and_tracks(clip, manifest, args.max_frames, with_tracks=True,
                                                with_motion=with_motion)
        if more is not None:
            tables.append(more)
            motions.append(more_motion)
    pooled_motion = pool_motion(tables, motions) if motion is not None else None
    return frame, pool_tracks(tables), pooled_motion, skipped


def left_out_warnings(skipped: dict) -> list[str]:
    """The warnings that name each pooled input left out (:func:`frame_and_pooled_tracks`) and why."""
    return [f"--pool: {path} left out: {why}" for path, why in skipped.items()]


def pooled_stills(paths: list[str], manifest, detect: bool):
    """Several stills of one camera's view as one (:mod:`topview.camera.stills`): their lined-up median and,
    with ``detect``, the road users of every still; no motion (stills have none); and ``{path: why}`` of the
    stills after the first left out (unreadable, a clip, another size or view)."""
    from topview.camera.stills import line_up, pool_stills
    from topview.io.images import ImageError, read_image
    from topview.io.video import STILL_SUFFIXES

    readable, images, skipped = [paths[0]], [read_image(paths[0], allow_greyscale=True)], {}
    for path in paths[1:]:
        if Path(path).suffix.lower() not in STILL_SUFFIXES:
            skipped[path] = "a clip among stills; pool clips with clips and stills with stills"
            continue
        try:
            images.append(read_image(path, allow_greyscale=True))
            readable.append(path)
        except ImageError as err:
            skipped[path] = str(err)
    kept, offsets, problems = line_up(images)
    skipped.update({readable[i]: f"against {paths[0]}: {problem}" for i, problem in problems.items()})
    images = [images[i] for i in kept]
    if len(images) == 2:
        log.warning("two stills pooled: their per-pixel median is their mean, so a road user in either stays in the "
                    "background, half-transparent; pool three or more")
    road_users = None
    if detect:
        from topview.detect.still import road_users_in_stills

        road_users = road_users_in_stills(images, manifest)
    background, tracks = pool_stills(images, road_users, offsets)
    return background, tracks, None, skipped


def manifest_and_day(args: argparse.Namespace):
    """The ``--manifest`` and ``--date`` of a day command; (None, None) after printing why they are unusable."""
    from datetime import date

    from topview.io.manifest import ManifestError, load_manifest

    try:
        return (said_camera_problems(load_manifest(args.manifest, skip_bad_cameras=True)),
                date.fromisoformat(args.date))
    except (ManifestError, ValueError, OSError) as err:
        print(f"error: {err}", file=sys.stderr)
        return None, None
