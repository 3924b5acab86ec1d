"""Stream frames from a clip, never holding the whole clip in memory.

Bad clips raise :class:`ClipError` naming the file and what is wrong with it, so a batch run can log the
clip and go on with the next one.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

import cv2
import numpy as np

from topview.io.images import frame_problem
from topview.types import ClipInfo

#: TfL JamCam camera ids look like ``00001.03601``; archive names carry them (``..._00001.03601.mp4``,
#: ``00001.03601-clip1.mp4``, ``JamCams_00001.03601``).
CAMERA_ID_RE = re.compile(r"(?<!\d)(\d{5}\.\d{5})(?!\d)")
STILL_SUFFIXES = {".jpg", ".jpeg", ".png", ".bmp", ".gif", ".webp", ".tif", ".tiff"}
_START_TIME_RE = re.compile(r"(\d{4}-\d{2}-\d{2})[_T](\d{2})[-:](\d{2})[-:](\d{2})(?:\.(\d+))?")


class ClipError(ValueError):
    """A clip that cannot be read: the message names the file and the reason."""

    def __init__(self, path: Path | str, reason: str):
        self.path = Path(path)
        self.reason = reason
        super().__init__(f"{self.path}: {reason}")


def camera_id_from_name(path: Path | str) -> str | None:
    """The TfL camera id in a file name, or None when the name carries none."""
    match = CAMERA_ID_RE.search(Path(path).name)
    return match.group(1) if match else None


def start_time_from_name(path: Path | str) -> datetime | None:
    """Clip start time (UTC) from archive names like ``2019-06-28_13-02-35.503167_...``."""
    match = _START_TIME_RE.search(Path(path).name)
    if not match:
        return None
    date, hh, mm, ss, frac = match.groups()
    micro = int((frac or "0")[:6].ljust(6, "0"))
    return datetime.fromisoformat(f"{date}T{hh}:{mm}:{ss}").replace(microsecond=micro, tzinfo=timezone.utc)


@dataclass(frozen=True)
class Frame:
    """One decoded frame: 0-based index, seconds from clip start, BGR uint8 pixels."""

    index: int
    t_s: float
    image_bgr: np.ndarray


def _open_quietly(path: Path) -> cv2.VideoCapture:
    """OpenCV's capture, without its own warning on a file it cannot open ("backend is generally available but
    can't be used to capture by name"): the ClipError that follows says what is wrong, and where."""
    level = cv2.utils.logging.getLogLevel()
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)
    try:
        return cv2.VideoCapture(str(path), cv2.CAP_FFMPEG)
    finally:
        cv2.utils.logging.setLogLevel(level)


class ClipReader:
    """Open a clip, check it, then stream its frames.

    >>> with ClipReader("clip.mp4") as clip:          # doctest: +SKIP
    ...     for frame in clip.frames(max_frames=50):
    ...         ...
    """

    def __init__(self, path: Path | str, camera_id: str | None = None):
        self.path = Path(path)
        if not self.path.exists():
            raise ClipError(self.path, "file does not exist")
        if not self.path.is_file():
            raise ClipError(self.path, "not a regular file")
        if self.path.stat().st_size == 0:
            raise ClipError(self.path, "file is empty (0 bytes)")
        if self.path.suffix.lower() in STILL_SUFFIXES:
            raise ClipError(self.path, f"a still image ({self.path.suffix}), not a video clip; "
                                       f"stills go through topview.io.images.read_image")
        self._cap = _open_quietly(self.path)
        if not self._cap.isOpened():
            raise ClipError(self.path, "not a readable video (the decoder could not open it; truncated or not a video?)")
        fps = float(self._cap.get(cv2.CAP_PROP_FPS))
        width = int(self._cap.get(cv2.CAP_PROP_FRAME_WIDTH))
        height = int(self._cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
        count = int(self._cap.get(cv2.CAP_PROP_FRAME_COUNT))
        if width <= 0 or height <= 0:
            self.close()
            raise ClipError(self.path, f"video stream has no picture size ({width}x{height})")
        if count <= 0:
            self.close()
            raise ClipError(self.path, "video stream has no frames")
        if not (0 < fps < 1000):
            self.close()
            raise ClipError(self.path, f"implausible frame rate {fps!r}")
        self.info = ClipInfo(
            path=self.path,
            camera_id=camera_id or camera_id_from_name(self.path),
            fps=fps,
            width=width,
            height=height,
            frame_count=count,
            start_time_utc=start_time_from_name(self.path),
        )
        self._started = False
        #: set by :meth:`frames` without ``strict`` when the stream ended before the frames it was asked for:
        #: (frames decoded, frames wanted)
        self.ended_early: tuple[int, int] | None = None

    def frames(self, max_frames: int | None = None, strict: bool = True, stride: int = 1) -> Iterator[Frame]:
        """Yield frames in order; with ``stride`` k only frames 0, k, 2k, ... (the others are grabbed, not
        converted to pixels). With ``strict``, a clip that ends before its stated frame count raises
        :class:`ClipError` after the frames it did decode (so they are not lost to the caller); without, it stops
        there and sets :attr:`ended_early`."""
        if self._started:
            raise RuntimeError(f"{self.path}: frames() can be iterated once per ClipReader")
        if stride < 1:
            raise ValueError(f"stride must be 1 or more, not {stride}")
        self._started = True
        wanted = self.info.frame_count if max_frames is None else min(max_frames, self.info.frame_count)
        decoded = 0
        while decoded < wanted:
            if decoded % stride:
                if not self._cap.grab():
                    break
                decoded += 1
                continue
            ok, image = self._cap.read()
            if not ok or image is None:
                break
            if decoded == 0:
                problem = frame_problem(image, allow_greyscale=True)
                if problem:
                    raise ClipError(self.path, f"first frame unusable: {problem}")
            # Frame-index time, not the container's rounded millisecond clock: fps may be 29.97.
            yield Frame(decoded, decoded / self.info.fps, image)
            decoded += 1
        if decoded == 0:
            raise ClipError(self.path, "no frame could be decoded")
        if decoded < wanted:
            self.ended_early = (decoded, wanted)
        if strict and decoded < wanted:
            raise ClipError(
                self.path, f"truncated or corrupt stream: decoded {decoded} of {wanted} frames stated by the "
                f"container, then the decoder stopped")

    def close(self) -> None:
        if getattr(self, "_cap", None) is not None:
            self._cap.release()
            self._cap = None

    def __enter__(self) -> "ClipReader":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def batched(frames: Iterator[Frame], size: int) -> Iterator[list[Frame]]:
    """Group a frame stream into lists of at most ``size`` frames."""
    batch: list[Frame] = []
    for frame in frames:
        batch.append(frame)
        if len(batch) == size:
            yield batch
            batch = []
    if batch:
        yield batch
