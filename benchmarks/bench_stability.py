"""What the focal-length stability check costs: the metric calibration of a frame with it, against the check
alone (three more line estimates on resampled copies, ``topview/camera/stability.py``), on the real JamCam clips'
backgrounds and BrnoCompSpeed's stills, and what it finds on each.

    python benchmarks/bench_stability.py [--data ../shared/data] [--repeats 3]

No tracks are given: the calibration's own cost, not that of the box fits.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd

from bench_lens import best_of, print_table, real_frames

HERE = Path(__file__).resolve().parent


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, default=HERE.parent.parent / "shared" / "data")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    from topview.camera.select import calibrate_clip
    from topview.camera.stability import focal_stability

    frames = real_frames(args.data)
    empty = pd.DataFrame(columns=["frame", "t_s", "track_id", "class", "x1", "y1", "x2", "y2"])
    rows = []
    for name, frame in frames:
        cal, geometry = calibrate_clip(frame, empty, mode="metric", lens="off")
        s = cal.evidence["stability"]

        def check():
            return focal_stability(frame, geometry.vp, cal.camera.focal_px, cal.camera.tilt_deg,
                                   cal.evidence["focal_source"])

        rows.append({"frame": name, "size": f"{frame.shape[1]}x{frame.shape[0]}",
                     "focal_px": round(cal.camera.focal_px), "source": cal.evidence["focal_source"][:22],
                     "focal_ratio": s["focal_ratio"], "stable": s["stable"],
                     "calibration_s": best_of(lambda: calibrate_clip(frame, empty, mode="metric", lens="off"),
                                              args.repeats),
                     "check_s": best_of(check, args.repeats)})
    df = pd.DataFrame(rows)
    print_table(df)
    for size, part in df.groupby("size"):
        print(f"median per {size} frame: the check {np.median(part['check_s']):.3f} s of "
              f"{np.median(part['calibration_s']):.3f} s for the whole calibration; stable on "
              f"{int(part['stable'].sum())} of {len(part)}")


if __name__ == "__main__":
    main()
