"""Did the camera move during a clip? A PTZ JamCam can be panned, tilted or switched to another preset while it
records, and a camera model of one view is wrong for another: its road users would be placed metres off.

The clip is sampled every 0.2 s. The camera moved between two samples 1 s apart where the phase correlation of the
two frames finds the whole image shifted by more than :data:`MOVED_WIDTH_SHARE` of its width; the view was cut
between two samples 0.2 s apart where their :func:`~topview.camera.view.background_signature` (without the
median) correlate below :data:`CUT_SIMILARITY`. The runs of samples between are steady views; neighbours that
show the same view (a large vehicle filled the frame for a moment) are joined, and the longest is the clip's.

Measured on the 12 real JamCam clips here (static cameras), frames compared 176 px wide: the largest 1 s shift
is 1.16 px (0.66% of the width; 07355), the lowest 0.2 s similarity 0.83 (06600), where two views of different
cameras correlate at most 0.54. A pan of 20 px of 352 over 2 s (a few degrees) shifts 5.1-5.9 px over 1 s on
every clip, so :data:`MOVED_WIDTH_SHARE` (2.1 px) sits between. A drift slower than about 1% of the width a
second is not seen. ``tests/test_steady.py`` checks the real clips, a cut between two of them, a pan and a zoom
over one.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from topview.camera.view import SAME_VIEW_MIN, background_signature, view_similarity

SAMPLE_S = 0.2
LAG_S = 1.0
#: a whole-image shift over :data:`LAG_S` above this share of the width is the camera moving
MOVED_WIDTH_SHARE = 0.012
#: two samples :data:`SAMPLE_S` apart correlating below this show different views (a preset change)
CUT_SIMILARITY = 0.7
#: the shortest steady view worth calibrating
MIN_STEADY_S = 2.0
_WIDTH = 176  # frames are compared at this width (so the thresholds hold for any resolution), and fast


@dataclass
class SteadyView:
    """The clip's longest steady view: frames ``start``..``stop`` (inclusive) of its ``frames``; ``moved_s``
    the (start, end) seconds where the camera moved or the view was cut (empty: it never did);
    ``background``: the median of the view's sampled frames, where the camera moved."""

    start: int
    stop: int
    frames: int
    fps: float
    moved_s: list[tuple[float, float]]
    background: np.ndarray | None = None

    @property
    def moved(self) -> bool:
        return bool(self.moved_s)

    @property
    def usable(self) -> bool:
        """A camera that never moved, or a steady view long enough to calibrate."""
        return self.stop >= self.start and (not self.moved or (self.stop - self.start + 1) / self.fps >= MIN_STEADY_S)

    def as_json(self) -> dict:
        return {"start_frame": self.start, "stop_frame": self.stop, "frames": self.frames,
                "moved_s": [[round(a, 2), round(b, 2)] for a, b in self.moved_s]}

    def warning(self, clip_name: str) -> str:
        spans = ", ".join(f"{a:.1f}-{b:.1f} s" if b > a else f"{a:.1f} s" for a, b in self.moved_s)
        if not self.usable:
            return (f"{clip_name}: the camera moved during the clip (a PTZ pan, zoom or preset change at {spans}) and held "
                    f"no view for {MIN_STEADY_S:g} s: nothing is calibrated; its tracks keep their image boxes, "
                    "with no ground positions")
        return (f"{clip_name}: the camera moved during the clip (a PTZ pan, zoom or preset change at {spans}); frames "
                f"{self.start}-{self.stop} ({(self.stop - self.start + 1) / self.fps:.1f} s, the longest steady "
                "view) are calibrated and placed, and the road users seen outside them keep their image boxes, with "
                "no ground positions")


def _gray(image: np.ndarray) -> np.ndarray:
    g = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image
    if g.shape[1] != _WIDTH:
        g = cv2.resize(g, (_WIDTH, max(1, round(g.shape[0] * _WIDTH / g.shape[1]))), interpolation=cv2.INTER_AREA)
    return g.astype(np.float32)


def _shift(a: np.ndarray, b: np.ndarray, window: np.ndarray) -> float:
    (dx, dy), _ = cv2.phaseCorrelate(a, b, window)
    return float(np.hypot(dx, dy))


def steady_segments(samples: list[np.ndarray], lag: int) -> list[tuple[int, int]]:
    """The steady runs of ``samples`` (grey frames at :data:`SAMPLE_S` spacing, already at ``_WIDTH``) as
    (first, last) sample indices, inclusive, in order; same-view neighbours joined."""
    n = len(samples)
    if n < 2:
        return [(0, n - 1)] if n else []
    window = cv2.createHanningWindow(samples[0].shape[::-1], cv2.CV_32F)
    limit = MOVED_WIDTH_SHARE * _WIDTH
    signatures = [background_signature(s) for s in samples]
    cut_after = np.array([view_similarity(a, b) < CUT_SIMILARITY for a, b in zip(signatures, signatures[1:])])
    view = np.r_[0, np.cumsum(cut_after)]  # which side of the cuts each sample is on
    step = np.array([_shift(a, b, window) for a, b in zip(samples, samples[1:])])  # over one sample
    moving = np.zeros(n, bool)
    lag = max(1, min(lag, n - 1))
    for i in range(n - lag):
        if view[i] == view[i + lag] and _shift(samples[i], samples[i + lag], window) > limit:
            # the steps of that second that moved their share (a static camera's jitter is not the move)
            j = i + np.flatnonzero(step[i:i + lag] > limit / lag)
            moving[j] = moving[j + 1] = True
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


def _same_view(samples, a: tuple[int, int], b: tuple[int, int], window, limit: float) -> bool:
    ma = np.median(np.stack(samples[a[0]:a[1] + 1]), axis=0)
    mb = np.median(np.stack(samples[b[0]:b[1] + 1]), axis=0)
    return (view_similarity(background_signature(ma), background_signature(mb)) >= SAME_VIEW_MIN
            and _shift(ma, mb, window) <= limit)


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
        return SteadyView(0, -1, 0, fps, [])
    runs = steady_segments([_gray(c) for c in colour], max(1, round(LAG_S / SAMPLE_S)))
    if len(runs) == 1 and runs[0] == (0, len(index) - 1):
        return SteadyView(0, frames - 1, frames, fps, [])
    # frame spans: a run reaches the clip's ends where it holds its first or last sample
    spans = [(0 if a == 0 else index[a], frames - 1 if b == len(index) - 1 else index[b] + step - 1) for a, b in runs]
    covered = np.zeros(frames, bool)
    for a, b in spans:
        covered[a:b + 1] = True
    moved = _gaps(covered, runs, index, fps)
    if not runs:
        return SteadyView(0, -1, frames, fps, moved or [(0.0, (frames - 1) / fps)])
    best = max(range(len(runs)), key=lambda k: spans[k][1] - spans[k][0])
    a, b = runs[best]
    background = np.median(np.stack(colour[a:b + 1]), axis=0).astype(np.uint8)
    return SteadyView(spans[best][0], spans[best][1], frames, fps, moved, background)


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
