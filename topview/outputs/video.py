"""An H.264 copy of a clip at the source's size and rate: with people blurred, for recordings that must not show
faces, or plain, for a source whose codec the Rerun viewer cannot play (MPEG-4 Part 2, MJPEG, ...). The default
recording references the source clip unchanged.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pandas as pd

from topview.io.video import ClipReader


def write_h264(src: Path | str, dst: Path | str, blur: pd.DataFrame | None = None, classes=("person", "bicycle"),
               max_frames: int | None = None, pad: float = 0.15, crf: int = 26) -> Path:
    """Encode ``src`` to ``dst`` with every box of ``classes`` in ``blur`` (a Tracks table; None blurs nothing)
    grown by ``pad`` and blurred beyond recognition."""
    import av

    boxes = blur[blur["class"].isin(classes)] if blur is not None else pd.DataFrame(columns=["frame", "x1", "y1",
                                                                                              "x2", "y2"])
    by_frame = {f: g[["x1", "y1", "x2", "y2"]].to_numpy(float) for f, g in boxes.groupby("frame")}
    with ClipReader(src) as reader:
        info = reader.info
        container = av.open(str(dst), mode="w", format="mp4")
        stream = container.add_stream("libx264", rate=int(round(info.fps)) or 25)
        stream.width, stream.height, stream.pix_fmt = info.width, info.height, "yuv420p"
        stream.options = {"crf": str(crf), "preset": "veryfast"}
        for frame in reader.frames(max_frames=max_frames, strict=False):
            img = frame.image_bgr.copy()
            for x1, y1, x2, y2 in by_frame.get(frame.index, ()):
                w, h = x2 - x1, y2 - y1
                xa, ya = int(max(0, x1 - pad * w)), int(max(0, y1 - pad * h))
                xb, yb = int(min(info.width, x2 + pad * w + 1)), int(min(info.height, y2 + pad * h + 1))
                if xb > xa and yb > ya:
                    roi = img[ya:yb, xa:xb]
                    k = max(3, (max(roi.shape[:2]) // 2) | 1)
                    img[ya:yb, xa:xb] = cv2.GaussianBlur(roi, (k, k), 0)
            out = av.VideoFrame.from_ndarray(np.ascontiguousarray(img), format="bgr24").reformat(format="yuv420p")
            out.pts = frame.index
            for packet in stream.encode(out):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
        container.close()
    return Path(dst)
