"""Does the truncated MobileNetV2 trunk of the VP regressor cost accuracy? The shipped model uses the first 14 of
the 19 feature blocks; this trains it and the full trunk the same way (same frames, split, frozen prefix, seed,
epochs) and prints their test-split errors and their inference time, in one run.

    python benchmarks/vp_trunk_depth.py [--blocks 14 19] [--epochs 6] [--freeze-blocks 11] [--scenes 2500] [--frames N]

It uses the synthetic frames of ``pipelines/train_vp.py`` (rendered, or reused, under ``.cache/vp_synth/``). Both
variants share the frozen blocks, whose output is computed once. A fixed epoch budget, not training to
convergence: on 2 cores each epoch of the full trunk takes minutes.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "pipelines"))


def inference_ms(model, frames: int = 30) -> float:
    """Milliseconds per 300x300 edge frame, batch 1, the whole network (torch, 2 threads)."""
    import torch

    x = model.normalise(torch.zeros(1, 300, 300, dtype=torch.uint8))
    model.eval()
    with torch.no_grad():
        model(x)
        t0 = time.perf_counter()
        for _ in range(frames):
            model(x)
    return (time.perf_counter() - t0) / frames * 1000


def main() -> None:
    import torch

    from topview.io.models import resolve_model
    from topview.nn.mobilenet_v2 import load_imagenet_features
    from topview.vp.cnn import build_model
    from train_vp import fit, frozen_features, make_dataset, predict, split_by_scene, test_metrics

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--blocks", type=int, nargs="+", default=[14, 19])
    ap.add_argument("--epochs", type=int, default=6)
    ap.add_argument("--patience", type=int, default=5)
    ap.add_argument("--freeze-blocks", type=int, default=11)
    ap.add_argument("--batch", type=int, default=256)
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--cache", type=Path, default=ROOT / ".cache" / "vp_synth")
    ap.add_argument("--scenes", type=int, default=2500, help="synthetic scenes (2 frames each; the measured run: 2500)")
    ap.add_argument("--frames", type=int, default=None, help="only the first N frames (a quick check of the script)")
    args = ap.parse_args()
    torch.set_num_threads(2)
    data = {k: v[:args.frames] for k, v in make_dataset(args.scenes, 2, args.cache).items()}
    idx = split_by_scene(data["scene"], np.random.default_rng(0))
    target = torch.from_numpy(data["vp"]).float()
    weights, _ = resolve_model("mobilenet_v2_imagenet")
    feats, rows = None, []
    for blocks in args.blocks:
        torch.manual_seed(0)
        model = build_model(blocks)
        model.trunk.load_state_dict(load_imagenet_features(weights, blocks).state_dict())
        if feats is None:  # the frozen prefix is the same ImageNet blocks in every variant
            feats = frozen_features(model, data["edges"], args.freeze_blocks, cache=args.cache.parent / "vp_features")
        t0 = time.time()
        history, best, state = fit(model, feats, target, idx, args.freeze_blocks, args.epochs, args.patience,
                                   args.batch, args.lr, np.random.default_rng(1))
        model.load_state_dict(state)
        pred = predict(model, feats, idx["test"], args.freeze_blocks)
        m = test_metrics(pred, data["vp"][idx["test"]], data["weather"][idx["test"]])
        rows.append({"trunk_blocks": blocks, "parameters": sum(p.numel() for p in model.parameters()),
                     "epochs": len(history), "best_val_logcosh": best, "test_nmse": m["test_normalised_mse"],
                     "test_median_deg": m["test_median_angle_deg_at_bottom_centre"],
                     "train_s_per_epoch": (time.time() - t0) / len(history), "inference_ms": inference_ms(model)})
        print(rows[-1], flush=True)
    print(pd.DataFrame(rows).to_string(index=False, float_format=lambda v: f"{v:.6g}"))


if __name__ == "__main__":
    main()
