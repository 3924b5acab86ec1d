"""Would a shallower trunk bring the VP CNN under its 10 ms target on this host? Times the shipped network cut
to its first N MobileNetV2 blocks, exported the way the shipped one is (``topview.vp.cnn.folded_network``) and run
by onnxruntime on 2 threads, batch 1, in interleaved rounds (the median round is printed).

    python benchmarks/vp_depth_speed.py [--blocks 7 9 11 14] [--rounds 7] [--frames 30]

Only the time is measured: a cut network keeps the trained blocks and gets untrained heads of the right width,
so its VP means nothing (what a shallower trunk costs in accuracy is ``benchmarks/vp_trunk_depth.py``'s job, by
training it). The early, high-resolution blocks carry most of the time, so cutting the late ones saves less
than their share of the blocks.
"""

from __future__ import annotations

import argparse
import io
import time

import numpy as np
import pandas as pd

from topview.nn.mobilenet_v2 import output_channels
from topview.vp.cnn import INPUT_SIZE, edges_300, folded_network, load_model

from bench_vp import clip_frames  # run as a script, benchmarks/ is on the path


def cut_session(blocks: int):
    """An onnxruntime session of the shipped network cut to ``blocks`` trunk blocks."""
    import onnxruntime as ort
    import torch

    model = load_model()
    if blocks < len(model.trunk):
        model.trunk = model.trunk[:blocks]
        width = output_channels(model.trunk)
        for head in (model.head_x, model.head_y):
            head[0] = torch.nn.Linear(width, head[0].out_features)
    buffer = io.BytesIO()
    torch.onnx.export(folded_network(model), (torch.zeros(1, INPUT_SIZE, INPUT_SIZE, dtype=torch.uint8),), buffer,
                      input_names=["edges"], output_names=["vp"], opset_version=17, dynamo=False)
    options = ort.SessionOptions()
    options.intra_op_num_threads = 2
    return ort.InferenceSession(buffer.getvalue(), options, providers=["CPUExecutionProvider"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--blocks", type=int, nargs="+", default=[7, 9, 11, 14])
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--frames", type=int, default=30)
    args = ap.parse_args()
    edges = [edges_300(f)[None] for f in clip_frames(args.frames)]
    sessions = {n: cut_session(n) for n in args.blocks}
    for s in sessions.values():  # warm-up
        s.run(None, {"edges": edges[0]})
    times: dict[int, list[float]] = {n: [] for n in sessions}
    for _ in range(args.rounds):
        for n, s in sessions.items():
            t0 = time.perf_counter()
            for e in edges:
                s.run(None, {"edges": e})
            times[n].append((time.perf_counter() - t0) / len(edges) * 1e3)
    print(f"network only, onnxruntime, 2 threads, batch 1; median (min) of {args.rounds} rounds of {len(edges)} frames")
    print(pd.DataFrame([{"trunk_blocks": n, "ms_per_frame": np.median(t), "min_ms": min(t)}
                        for n, t in times.items()]).to_string(index=False, float_format="{:.1f}".format))


if __name__ == "__main__":
    main()
