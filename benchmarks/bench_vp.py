"""Milliseconds per frame of each VP method on 2 cores (JamCam-sized frames; the CNN target is <= 10 ms), with
both CNN backends measured in the same run.

    python benchmarks/bench_vp.py [--frames 30]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import pandas as pd

from topview.io.video import ClipReader
from topview.vp.cnn import CnnVP, edges_300
from topview.vp.lines import estimate_lines

ROOT = Path(__file__).resolve().parent.parent
CLIP = ROOT.parent / "shared/data/jamcam_labelled/videos/2019-06-28_13-02-35.503167_00001.03601.mp4"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=30)
    args = ap.parse_args()
    with ClipReader(CLIP) as reader:
        frames = [f.image_bgr for f in reader.frames(max_frames=args.frames)]
    edges = [edges_300(f) for f in frames]
    rows = []
    for backend in ("onnx", "torch"):
        cnn = CnnVP(threads=2, backend=backend)
        cnn.estimate(frames[0])  # warm-up
        t0 = time.perf_counter()
        for f in frames:
            edges_300(f)
        pre = (time.perf_counter() - t0) / len(frames)
        t0 = time.perf_counter()
        for e in edges:
            cnn.predict_normalised(e[None])
        net = (time.perf_counter() - t0) / len(frames)
        t0 = time.perf_counter()
        cnn.predict_normalised(np.stack(edges))
        batched = (time.perf_counter() - t0) / len(frames)
        rows.append({"method": f"cnn {backend} (edges + network, batch 1)", "ms_per_frame": 1e3 * (pre + net)})
        rows.append({"method": f"cnn {backend} network only, batch 1", "ms_per_frame": 1e3 * net})
        rows.append({"method": f"cnn {backend} network only, batch {len(frames)}", "ms_per_frame": 1e3 * batched})
    t0 = time.perf_counter()
    for f in frames[:10]:
        estimate_lines(f)
    rows.append({"method": "lines", "ms_per_frame": 1e3 * (time.perf_counter() - t0) / 10})
    print("input 300x300 edges; onnx = onnxruntime on the exported network (the default), torch = eager PyTorch")
    print(pd.DataFrame(rows).to_string(index=False, float_format="{:.1f}".format))


if __name__ == "__main__":
    main()
