"""Training speed of the VP regressor's trainable blocks by arithmetic and memory layout: the choice behind
``pipelines/train_vp.py --precision``. One Adam step on a batch of cached frozen features (the 11-block prefix's
output), fp32 and bf16 autocast, contiguous and channels-last, in one run.

    python benchmarks/vp_train_precision.py [--batch 256] [--repeats 3]

bf16 pays off where the CPU has bfloat16 matrix units (``amx_bf16`` / ``avx512_bf16`` in /proc/cpuinfo); without
them autocast is emulated and slower.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "pipelines"))


def main() -> None:
    import torch

    from topview.vp.cnn import build_model
    from train_vp import train_step

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--batch", type=int, default=256)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--freeze-blocks", type=int, default=11)
    args = ap.parse_args()
    torch.set_num_threads(2)
    torch.manual_seed(0)
    flags = Path("/proc/cpuinfo").read_text() if Path("/proc/cpuinfo").exists() else ""
    print(f"CPU bf16 units: {', '.join(f for f in ('amx_bf16', 'avx512_bf16') if f in flags) or 'none found'}")
    model = build_model(14)
    fb = args.freeze_blocks
    for p in model.trunk[:fb].parameters():
        p.requires_grad = False
    with torch.no_grad():  # the cached features' shape: the frozen prefix's output on a 300x300 frame
        shape = model.trunk[:fb](torch.zeros(1, 3, 300, 300)).shape[1:]
    x = torch.randn(args.batch, *shape)
    y = torch.rand(args.batch, 2)
    opt = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], 1e-3)
    rows = []
    for bf16 in (False, True):
        for layout in (torch.contiguous_format, torch.channels_last):
            model.to(memory_format=layout)
            xx = x.contiguous(memory_format=layout)
            times = []
            for _ in range(args.repeats + 1):  # the first step warms up
                t0 = time.perf_counter()
                train_step(model, opt, xx, y, fb, bf16, layout)  # the step train_vp's fit runs
                times.append(time.perf_counter() - t0)
            rows.append({"arithmetic": "bf16 autocast" if bf16 else "fp32",
                         "layout": "channels-last" if layout is torch.channels_last else "contiguous",
                         "ms_per_frame": 1000 * float(np.median(times[1:])) / args.batch})
    print(pd.DataFrame(rows).to_string(index=False, float_format="{:.1f}".format))


if __name__ == "__main__":
    main()
