"""Milliseconds per frame of each VP method on 2 cores (JamCam-sized frames; the CNN target is <= 10 ms), with
both CNN backends measured in the same run, in interleaved rounds (the median round is printed: this machine is
noisy), and the throughput of two single-threaded workers side by side, as the nightly's two workers run it.
``--compare-onnx OLD.onnx`` times another export of the network beside the shipped one, round by round.

    python benchmarks/bench_vp.py [--frames 30] [--rounds 5] [--compare-onnx OLD.onnx]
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


def clip_frames(n: int) -> list[np.ndarray]:
    """The first ``n`` frames (BGR) of the labelled JamCam clip the VP timings use."""
    with ClipReader(CLIP) as reader:
        return [f.image_bgr for f in reader.frames(max_frames=n)]


def run(net, edges: np.ndarray) -> np.ndarray:
    """One forward pass of a CnnVP or of a bare onnxruntime session (an export to compare)."""
    if isinstance(net, CnnVP):
        return net.predict_normalised(edges)
    return net.run(None, {"edges": edges})[0]


def _one_thread_worker(n_frames: int, rounds: int, barrier, results) -> None:
    """Edges + network of ``n_frames`` frames on one thread, ``rounds`` times, each round started together with
    the other worker's (``barrier``): two such workers are the nightly's two single-threaded workers."""
    frames = clip_frames(n_frames)
    net = CnnVP(threads=1, backend="onnx")
    net.predict_normalised(edges_300(frames[0])[None])  # warm-up
    for _ in range(rounds):
        barrier.wait()
        t0 = time.perf_counter()
        for f in frames:
            net.predict_normalised(edges_300(f)[None])
        results.put(time.perf_counter() - t0)


def two_workers_ms(n_frames: int, rounds: int) -> float:
    """Milliseconds a frame of two single-threaded workers side by side (the median round's slower worker's time
    over the two workers' frames): the throughput the nightly's two workers get, one core each."""
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    barrier, results = ctx.Barrier(2), ctx.Queue()
    workers = [ctx.Process(target=_one_thread_worker, args=(n_frames, rounds, barrier, results)) for _ in range(2)]
    for w in workers:
        w.start()
    seconds = [results.get(timeout=600) for _ in range(2 * rounds)]
    for w in workers:
        w.join()
    slower = np.maximum(seconds[0::2], seconds[1::2])  # results arrive round by round, two a round
    return 1e3 * float(np.median(slower)) / (2 * n_frames)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--compare-onnx", type=Path, default=None)
    args = ap.parse_args()
    frames = clip_frames(args.frames)
    edges = [edges_300(f) for f in frames]
    networks = {"onnx": CnnVP(threads=2, backend="onnx"), "torch": CnnVP(threads=2, backend="torch")}
    if args.compare_onnx:
        import onnxruntime as ort

        options = ort.SessionOptions()
        options.intra_op_num_threads = 2
        other = ort.InferenceSession(str(args.compare_onnx), options, providers=["CPUExecutionProvider"])
        networks["onnx " + args.compare_onnx.name] = other
    for net in networks.values():  # warm-up
        run(net, edges[0][None])
    times: dict[str, list[float]] = {}
    for _ in range(args.rounds):
        t0 = time.perf_counter()
        for f in frames:
            edges_300(f)
        times.setdefault("edges", []).append((time.perf_counter() - t0) / len(frames))
        for name, net in networks.items():
            t0 = time.perf_counter()
            for e in edges:
                run(net, e[None])
            times.setdefault(f"{name} 1", []).append((time.perf_counter() - t0) / len(frames))
            t0 = time.perf_counter()
            run(net, np.stack(edges))
            times.setdefault(f"{name} {len(frames)}", []).append((time.perf_counter() - t0) / len(frames))
    med = {k: 1e3 * float(np.median(v)) for k, v in times.items()}
    rows = []
    for name in networks:
        rows.append({"method": f"cnn {name} (edges + network, batch 1)", "ms_per_frame": med["edges"] + med[f"{name} 1"]})
        rows.append({"method": f"cnn {name} network only, batch 1", "ms_per_frame": med[f"{name} 1"]})
        rows.append({"method": f"cnn {name} network only, batch {len(frames)}", "ms_per_frame": med[f"{name} {len(frames)}"]})
    if args.compare_onnx:
        ratios = np.array(times["onnx 1"]) / np.array(times[f"onnx {args.compare_onnx.name} 1"])
        print(f"shipped / {args.compare_onnx.name}, network at batch 1, round by round: {np.round(ratios, 2).tolist()}")
    rows.append({"method": "cnn onnx (edges + network), two 1-thread workers side by side, a frame each",
                 "ms_per_frame": two_workers_ms(len(frames), args.rounds)})
    t0 = time.perf_counter()
    for f in frames[:10]:
        estimate_lines(f)
    rows.append({"method": "lines", "ms_per_frame": 1e3 * (time.perf_counter() - t0) / 10})
    print(f"input 300x300 edges; onnx = onnxruntime on the exported network (the default), torch = eager PyTorch; "
          f"median of {args.rounds} rounds of {len(frames)} frames")
    print(pd.DataFrame(rows).to_string(index=False, float_format="{:.1f}".format))


if __name__ == "__main__":
    main()
