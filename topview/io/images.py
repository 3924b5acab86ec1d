"""Read single stills and reject the faulty frames TfL serves (placeholders, greyscale, decoder smear)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np


class ImageError(ValueError):
    """A still that cannot be used: the message names the file and the reason."""

    def __init__(self, path: Path | str, reason: str):
        self.path = Path(path)
        self.reason = reason
        super().__init__(f"{self.path}: {reason}")


#: TfL's "camera offline" and "in use keeping London moving" cards are mostly one flat grey; a real view
#: (even sky or tarmac, which carry noise and JPEG texture) has no colour covering this share of its pixels.
MAX_FLAT_SHARE = 0.30
#: Share of image rows that (almost) repeat the row above before we call the frame smeared by the decoder.
MAX_REPEATED_ROW_SHARE = 0.25


def frame_problem(image_bgr: np.ndarray, allow_greyscale: bool = False) -> str | None:
    """Why a decoded frame is unusable, or None when it looks like a real camera view."""
    if image_bgr.ndim != 3 or image_bgr.shape[2] != 3:
        return f"expected a 3-channel colour image, got shape {image_bgr.shape}"
    small = image_bgr[::2, ::2].reshape(-1, 3)
    _, counts = np.unique(small.view(np.dtype((np.void, 3))), return_counts=True)
    flat_share = counts.max() / len(small)
    if flat_share > MAX_FLAT_SHARE:
        return (f"looks like a TfL placeholder card (camera offline / in use): {flat_share:.0%} of pixels are one "
                f"flat colour, a real view has at most a few percent")
    chroma = np.abs(small[:, 0].astype(np.int16) - small[:, 2]).mean() + np.abs(
        small[:, 1].astype(np.int16) - small[:, 2]).mean()
    if not allow_greyscale and chroma < 1.0:
        return "greyscale frame (all three channels equal): TfL serves these when a camera is forced to mono"
    rows = image_bgr.astype(np.int16)
    row_change = np.abs(np.diff(rows, axis=0)).mean(axis=(1, 2))
    repeated = float((row_change < 0.5).mean())
    if repeated > MAX_REPEATED_ROW_SHARE:
        return (f"corrupt frame: {repeated:.0%} of rows repeat the row above (decoder smear of a broken "
                f"transfer), more than the {MAX_REPEATED_ROW_SHARE:.0%} allowed")
    return None


def read_image(path: Path | str, allow_greyscale: bool = False) -> np.ndarray:
    """Read a still as BGR uint8, raising :class:`ImageError` for empty, undecodable or faulty frames."""
    path = Path(path)
    if not path.exists():
        raise ImageError(path, "file does not exist")
    if path.stat().st_size == 0:
        raise ImageError(path, "file is empty (0 bytes)")
    data = np.fromfile(path, dtype=np.uint8)
    image = cv2.imdecode(data, cv2.IMREAD_COLOR)
    if image is None:
        raise ImageError(path, f"not a decodable image ({len(data)} bytes; starts with {bytes(data[:8])!r})")
    problem = frame_problem(image, allow_greyscale=allow_greyscale)
    if problem:
        raise ImageError(path, problem)
    return image
