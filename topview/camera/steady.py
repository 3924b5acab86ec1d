"""Did the camera move during a clip? A PTZ JamCam can be panned, tilted, zoomed or switched to another preset
while it records, and a camera model of one view is wrong for another: its road users would be placed metres off.

The clip is sampled every 0.2 s. The camera moved between two samples 1 s apart where the phase correlation of the
two frames finds the whole image shifted by more than :data:`MOVED_WIDTH_SHARE` of its width; the view was cut
between two samples 0.2 s apart where their :func:`~topview.camera.view.background_signature` (without the
median) correlate below :data:`CUT_SIMILARITY`. The runs of samples between are steady; runs that show one view
(a large vehicle filled the frame for a moment, or the camera came back to its preset) are one, and the view held
longest is the clip's. A sample showing no view (TfL's placeholder card, a corrupt frame: :func:`shows_no_view`)
belongs to none.

Measured on the 12 real JamCam clips here (static cameras), frames compared 176 px wide: the largest 1 s shift
is 1.16 px (0.66% of the width; 07355), the lowest 0.2 s similarity 0.83 (06600), where two views of different
cameras correlate at most 0.54. A pan of 20 px of 352 over 2 s (a few degrees) shifts 5.1-5.9 px over 1 s on
every clip, so :data:`MOVED_WIDTH_SHARE` (2.1 px) sits between. A drift slower than about 1% of the width a
second is not seen. ``tests/test_steady.py`` checks the real clips, cuts between two of them (and back), pans
and a zoom over one, TfL's placeholder card and a flat-shaded synthetic scene.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from topview.camera.view import SAME_VIEW_MIN, background_signature, view_similarity
from topview.io.images import MAX_FLAT_SHARE, MAX_REPEATED_ROW_SHARE

SAMPLE_S = 0.2
LAG_S = 1.0
#: a whole-image shift over :data:`LAG_S` above this share of the width is the camera moving
MOVED_WIDTH_SHARE = 0.012
#: two samples :data:`SAMPLE_S` apart correlating below this show different views (a preset change)
CUT_SIMILARITY = 0.7
#: two runs whose medians align (within the shift above) at a phase-correlation peak of this or more are one view
#: (runs of one clip measured 0.20 or more, views of two cameras at most 0.15, and those 9.9 px apart or more)
SAME_VIEW_PEAK = 0.15
#: the shortest steady view worth calibrating
MIN_STEADY_S = 2.0
_WIDTH = 176  # frames are compared at this width (so the thresholds hold for any resolution), and fast


@dataclass
class SteadyView:
    """The view the clip's camera held longest: its frame ``spans`` ((first, last) inclusive, in order; several
    where the camera left the view and came back to it, as a PTZ camera returns to its preset) of the clip's
    ``frames``; ``moved_s`` the (start, end) seconds where the camera moved or the view was cut (empty: it never
    did), ``no_view_s`` those where the clip showed no view (a TfL placeholder card, a corrupt frame);
    ``background``: the median of the view's sampled frames, where the view did not hold the whole clip."""

    spans: list[tuple[int, int]]
    frames: int
    fps: float
    moved_s: list[tuple[float, float]]
    background: np.ndarray | None = None
    no_view_s: list[tuple[float, float]] = field(default_factory=list)

    @property
    def interrupted(self) -> bool:
        """The view did not hold the whole clip: the camera moved, or showed no view for a while."""
        return bool(self.moved_s or self.no_view_s)

    @property
    def held_frames(self) -> int:
        return sum(b - a + 1 for a, b in self.spans)

    @property
    def seconds(self) -> float:
        return self.held_frames / self.fps

    @property
    def usable(self) -> bool:
        """A camera that never moved, or a view held long enough to calibrate: :data:`MIN_STEADY_S`, or half of a
        shorter clip."""
        return bool(self.spans) and (not self.interrupted or self.seconds >= MIN_STEADY_S
                                     or 2 * self.held_frames >= self.frames)

    def as_json(self) -> dict:
        return {"view_frames": [[a, b] for a, b in self.spans], "frames": self.frames,
                "moved_s": [[round(a, 2), round(b, 2)] for a, b in self.moved_s],
                "no_view_s": [[round(a, 2), round(b, 2)] for a, b in self.no_view_s]}

    def warning(self, clip_name: str) -> str:
        what = " and ".join(
            [f"the camera moved during the clip (a PTZ pan, zoom or preset change at {said_moves(self.moved_s)})"]
            * bool(self.moved_s)
            + [f"it showed no view at {said_moves(self.no_view_s)} (a TfL placeholder card or corrupt frames)"]
            * bool(self.no_view_s))
        if not self.usable:
            return (f"{clip_name}: {what}, and it held no view for {MIN_STEADY_S:g} s or half the clip: nothing is "
                    "calibrated; its tracks keep their image boxes, with no ground positions")
        return (f"{clip_name}: {what}; frames {said_spans(self.spans)} ({self.seconds:.1f} s, the view it held "
                "longest) are calibrated and placed, and the road users seen outside them keep their image boxes, "
                "with no ground positions")


def said_moves(moved_s) -> str:
    """``moved_s`` as a reader reads it: "4.0-5.8 s, 6.4 s" (an instant is a cut)."""
    return ", ".join(f"{a:.1f}-{b:.1f} s" if b > a else f"{a:.1f} s" for a, b in moved_s)


def said_spans(spans) -> str:
    """Frame spans as a reader reads them: "0-69 and 170-239"."""
    return " and ".join(f"{a}-{b}" for a, b in spans)


def frames_in(frame, spans: list[tuple[int, int]]) -> np.ndarray:
    """Which of the frame numbers ``frame`` lie in one of ``spans`` ((first, last), inclusive)."""
    frame = np.asarray(frame)
    inside = np.zeros(frame.shape, bool)
    for a, b in spans:
        inside |= (frame >= a) & (frame <= b)
    return inside


def rows_in_view(table, spans: list[tuple[int, int]] | None):
    """The rows of a per-frame table (tracks, feature points; None passes) in ``spans``; all where None."""
    if table is None or spans is None:
        return table
    return table[frames_in(table["frame"], spans)]


def _gray(image: np.ndarray) -> np.ndarray:
    g = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image
    if g.shape[1] != _WIDTH:
        g = cv2.resize(g, (_WIDTH, max(1, round(g.shape[0] * _WIDTH / g.shape[1]))), interpolation=cv2.INTER_AREA)
    return g.astype(np.float32)


def shows_no_view(image_bgr: np.ndarray, gray: np.ndarray) -> bool:
    """A sample that is a TfL placeholder card (one flat colour over :data:`MAX_FLAT_SHARE` of it) or a corrupt
    frame (over :data:`MAX_REPEATED_ROW_SHARE` of its rows repeating the one above): the tests of
    :func:`~topview.io.images.frame_problem`, the colours counted on about 25,000 of the frame's pixels and the rows
    on its small grey copy ``gray`` (:func:`_gray`), 0.6 against 7.0 ms a 352x288 frame. Counted on pixels, not on
    an averaged copy: averaging makes a synthetic scene's flat-shaded road one grey (0.34 of a 704x576 frame at 176
    px wide, 0.12 in colour on its pixels). The 12 real clips' samples are at most 0.028 one colour, no row repeats;
    the 12 synthetic clips' 0.23; TfL's placeholder still 0.79, its corrupt one 0.47 of rows."""
    step = max(2, int(np.sqrt(image_bgr.shape[0] * image_bgr.shape[1] / 25_000)))
    b, g, r = (image_bgr[::step, ::step, k].astype(np.int32).ravel() for k in range(3))
    colours = b << 16 | g << 8 | r
    if np.unique(colours, return_counts=True)[1].max() > MAX_FLAT_SHARE * len(colours):
        return True
    return bool((np.abs(np.diff(gray, axis=0)).mean(axis=1) < 0.5).mean() > MAX_REPEATED_ROW_SHARE)


def _shift(a: np.ndarray, b: np.ndarray, window: np.ndarray) -> float:
    return _phase(a, b, window)[0]


def _phase(a: np.ndarray, b: np.ndarray, window: np.ndarray) -> tuple[float, float]:
    """How far (px) the whole of ``b`` is shifted from ``a``, and the phase correlation's peak (0-1)."""
    (dx, dy), peak = cv2.phaseCorrelate(a, b, window)
    return float(np.hypot(dx, dy)), float(peak)


def steady_segments(samples: list[np.ndarray], lag: int, no_view: np.ndarray | None = None) -> list[tuple[int, int]]:
    """The steady runs of ``samples`` (grey frames at :data:`SAMPLE_S` spacing, already at ``_WIDTH``) as
    (first, last) sample indices, inclusive, in order; neighbours of one view joined. ``no_view``: samples that
    show none (:func:`shows_no_view`), in no run."""
    n = len(samples)
    no_view = np.zeros(n, bool) if no_view is None else np.asarray(no_view, bool)
    if n < 2:
        return [(0, n - 1)] if n and not no_view.any() else []
    window = cv2.createHanningWindow(samples[0].shape[::-1], cv2.CV_32F)
    limit = MOVED_WIDTH_SHARE * _WIDTH
    signatures = [background_signature(s) for s in samples]
    cut_after = np.array([view_similarity(a, b) < CUT_SIMILARITY for a, b in zip(signatures, signatures[1:])])
    view = np.r_[0, np.cumsum(cut_after)]  # which side of the cuts each sample is on
    step = np.array([_shift(a, b, window) for a, b in zip(samples, samples[1:])])  # over one sample
    moving = np.zeros(n, bool)
    lag = max(1, min(lag, n - 1))
    for i in range(n - lag):
        if no_view[i] or no_view[i + lag]:
            continue
        if view[i] == view[i + lag] and _shift(samples[i], samples[i + lag], window) > limit:
            # the steps of that second that moved their share (a static camera's jitter is not the move)
            j = i + np.flatnonzero(step[i:i + lag] > limit / lag)
            moving[j] = moving[j + 1] = True
    moving |= no_view
    runs, start = [], None
    for i in range(n):
        if moving[i]:
            if start is not None:
                runs.append((start, i - 1))
            start = None
            continue
        if start is None:
            start = i
        if i == n - 1 or cut_after[i]:
            runs.append((start, i))
            start = None
    joined: list[tuple[int, int]] = []
    for run in runs:
        if joined and _same_view(samples, joined[-1], run, window, limit):
            joined[-1] = (joined[-1][0], run[1])
        else:
            joined.append(run)
    return joined


def view_groups(samples: list[np.ndarray], runs: list[tuple[int, int]]) -> list[int]:
    """Which view each steady run shows: runs of one view (the camera came back to it) share a number."""
    window = cv2.createHanningWindow(samples[0].shape[::-1], cv2.CV_32F)
    limit = MOVED_WIDTH_SHARE * _WIDTH
    group: list[int] = []
    for k, run in enumerate(runs):
        same = [group[j] for j in range(k) if _same_view(samples, runs[j], run, window, limit)]
        group.append(same[0] if same else max(group, default=-1) + 1)
    return group


def _same_view(samples, a: tuple[int, int], b: tuple[int, int], window, limit: float) -> bool:
    """Whether two runs of samples show one view: their medians align, with a clear peak or like signatures.
    Traffic alone can take the signatures apart (07355's first and last 2.8 s correlate at 0.57, its queue
    changed), but not the static scene's alignment (shifted 0.27 px, peak 0.20)."""
    ma = np.median(np.stack(samples[a[0]:a[1] + 1]), axis=0)
    mb = np.median(np.stack(samples[b[0]:b[1] + 1]), axis=0)
    shift, peak = _phase(ma, mb, window)
    return shift <= limit and (peak >= SAME_VIEW_PEAK or
                               view_similarity(background_signature(ma), background_signature(mb)) >= SAME_VIEW_MIN)


def steady_view(path: Path | str, max_frames: int | None = None) -> SteadyView:
    """Where the camera held still longest in the clip at ``path`` (see the module's docstring)."""
    from topview.io.video import ClipReader

    with ClipReader(path) as reader:
        fps = reader.info.fps or 25.0
        step = max(1, round(fps * SAMPLE_S))
        colour, index = [], []
        for f in reader.frames(max_frames=max_frames, strict=False, stride=step):
            colour.append(f.image_bgr)
            index.append(f.index)
        wanted = reader.info.frame_count if max_frames is None else min(max_frames, reader.info.frame_count)
        frames = reader.ended_early[0] if reader.ended_early is not None else wanted
    if not index:
        return SteadyView([], 0, fps, [])
    samples = [_gray(c) for c in colour]
    no_view = np.array([shows_no_view(c, s) for c, s in zip(colour, samples)])
    runs = steady_segments(samples, max(1, round(LAG_S / SAMPLE_S)), no_view)
    if len(runs) == 1 and runs[0] == (0, len(index) - 1):
        return SteadyView([(0, frames - 1)], frames, fps, [])
    # frame spans: a run reaches the clip's ends where it holds its first or last sample
    spans = [(0 if a == 0 else index[a], frames - 1 if b == len(index) - 1 else index[b] + step - 1) for a, b in runs]
    covered, blank = np.zeros(frames, bool), np.zeros(frames, bool)
    for a, b in spans:
        covered[a:b + 1] = True
    for i in np.flatnonzero(no_view):
        blank[index[i]:index[i] + step] = True
    blank &= ~covered
    moved = _gaps(covered | blank, runs, index, fps)
    no_view_s = _gaps(~blank, [], index, fps)
    if not runs:
        return SteadyView([], frames, fps, moved or ([] if no_view_s else [(0.0, (frames - 1) / fps)]),
                          no_view_s=no_view_s)
    group = np.array(view_groups(samples, runs))
    length = np.array([b - a + 1 for a, b in spans])
    best = max(set(group.tolist()), key=lambda g: length[group == g].sum())
    held = [k for k in range(len(runs)) if group[k] == best]
    picked = np.concatenate([np.arange(runs[k][0], runs[k][1] + 1) for k in held])
    background = np.median(np.stack([colour[i] for i in picked]), axis=0).astype(np.uint8)
    return SteadyView([spans[k] for k in held], frames, fps, moved, background, no_view_s)


def _gaps(covered: np.ndarray, runs, index, fps: float) -> list[tuple[float, float]]:
    """Seconds where no steady view holds (the camera moving) and the instants of cuts between two runs, spans
    less than a sample apart merged (a zoom cuts at every sample)."""
    spans = []
    edges = np.flatnonzero(np.diff(np.r_[1, covered.astype(np.int8), 1]))
    for a, b in zip(edges[::2], edges[1::2]):  # runs of uncovered frames
        spans.append((float(a / fps), float((b - 1) / fps)))
    for (_, b1), (a2, _) in zip(runs, runs[1:]):
        if a2 == b1 + 1:  # a cut: the runs touch
            spans.append((float(index[a2] / fps),) * 2)
    merged: list[tuple[float, float]] = []
    for a, b in sorted(spans):
        if merged and a - merged[-1][1] <= SAMPLE_S + 1e-6:
            merged[-1] = (merged[-1][0], max(b, merged[-1][1]))
        else:
            merged.append((a, b))
    return merged
