"""What the lens check costs: ``estimate_lens`` and the metric calibration with it (``lens="auto"``, the default)
and without it (``lens="off"``), per frame, on the real JamCam clips' backgrounds and BrnoCompSpeed's stills.

    python benchmarks/bench_lens.py [--data ../shared/data] [--repeats 3]

No tracks are given: this is the calibration's own cost (VP, lens, lanes), not that of the box fits.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import cv2
import numpy as np
import pandas as pd

HERE = Path(__file__).resolve().parent


def print_table(df: pd.DataFrame) -> None:
    """A benchmark's per-frame table, seconds to the millisecond."""
    pd.set_option("display.width", 200)
    print(df.to_string(index=False, float_format="{:.3f}".format))


def data_and_repeats(doc: str) -> argparse.Namespace:
    """The real-data benchmarks' two options: ``--data`` (the shared data folder) and ``--repeats`` (best of)."""
    ap = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, default=HERE.parent.parent / "shared" / "data")
    ap.add_argument("--repeats", type=int, default=3)
    return ap.parse_args()


def best_of(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(min(times))


def real_frames(data: Path, brno_views: int | None = None) -> list[tuple[str, np.ndarray]]:
    """(name, frame): the real JamCam clips' backgrounds (what a clip is calibrated on), then BrnoCompSpeed's
    1080p stills (the first ``brno_views`` of them, or all)."""
    from topview.camera.view import clip_background

    frames = [(p.stem[-17:], clip_background(p)) for p in sorted(data.glob("jamcam_clips/*.mp4"))]
    frames += [(p.stem[-11:], clip_background(p)) for p in sorted(data.glob("jamcam_labelled/videos/*.mp4"))]
    frames += [(p.parent.name, cv2.imread(str(p)))
               for p in sorted(data.glob("brnocompspeed/dataset/session*/screen.png"))[:brno_views]]
    return frames


def main() -> None:
    args = data_and_repeats(__doc__)
    from topview.camera.lens import estimate_lens
    from topview.camera.select import calibrate_clip

    frames = real_frames(args.data, brno_views=4)
    empty = pd.DataFrame(columns=["frame", "t_s", "track_id", "class", "x1", "y1", "x2", "y2"])
    rows = []
    for name, frame in frames:
        found = estimate_lens(frame)
        rows.append({"frame": name, "size": f"{frame.shape[1]}x{frame.shape[0]}", "k": found.k,
                     "corrected": found.applied,
                     "estimate_lens_s": best_of(lambda: estimate_lens(frame), args.repeats),
                     "calibrate_auto_s": best_of(lambda: calibrate_clip(frame, empty, mode="metric"), args.repeats),
                     "calibrate_off_s": best_of(lambda: calibrate_clip(frame, empty, mode="metric", lens="off"),
                                                args.repeats)})
    df = pd.DataFrame(rows)
    df["ratio_auto_vs_off"] = df["calibrate_auto_s"] / df["calibrate_off_s"]
    print_table(df)
    small = df["size"] == "352x288"
    print(f"\nmedian per 352x288 frame: estimate_lens {np.median(df.loc[small, 'estimate_lens_s']):.3f} s, "
          f"calibration {np.median(df.loc[small, 'calibrate_auto_s']):.3f} s with it, "
          f"{np.median(df.loc[small, 'calibrate_off_s']):.3f} s without")


if __name__ == "__main__":
    main()
