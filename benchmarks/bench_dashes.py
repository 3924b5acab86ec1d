"""What the broken-line scale costs: the metric calibration with the road's dash standards given
(``dash_patterns``, from ``geometry.lane_dashes_m``) and without, per frame, on the real JamCam clips' backgrounds
and BrnoCompSpeed's stills, and how many broken lines each finds.

    python benchmarks/bench_dashes.py [--data ../shared/data] [--repeats 3]

The patterns: the Czech ones on BrnoCompSpeed, and for the JamCam clips a guess at the UK's (2 + 7, 4 + 5,
1 + 5 m), for the cost only. No tracks are given: the calibration's own cost, not that of the box fits.
"""

from __future__ import annotations

import cv2
import numpy as np
import pandas as pd

from bench_lens import best_of, data_and_repeats, print_table

CZECH = [(3.0, 6.0), (6.0, 12.0), (1.5, 1.5)]
UK_GUESS = [(2.0, 7.0), (4.0, 5.0), (1.0, 5.0)]


def main() -> None:
    args = data_and_repeats(__doc__)
    from topview.camera.select import calibrate_clip
    from topview.camera.view import clip_background

    frames = [(p.stem[-17:], clip_background(p), UK_GUESS) for p in sorted(args.data.glob("jamcam_clips/*.mp4"))]
    frames += [(p.parent.name, cv2.imread(str(p)), CZECH)
               for p in sorted(args.data.glob("brnocompspeed/dataset/session*/screen.png"))]
    empty = pd.DataFrame(columns=["frame", "t_s", "track_id", "class", "x1", "y1", "x2", "y2"])
    rows = []
    for name, frame, patterns in frames:
        cal, _ = calibrate_clip(frame, empty, mode="metric", dash_patterns=patterns)
        source = cal.evidence["scale_source"]
        rows.append({"frame": name, "size": f"{frame.shape[1]}x{frame.shape[0]}",
                     "dashes": source[source.index("lane dashes"):].split(";")[0] if "lane dashes" in source else "",
                     "with_s": best_of(lambda: calibrate_clip(frame, empty, mode="metric", dash_patterns=patterns),
                                       args.repeats),
                     "without_s": best_of(lambda: calibrate_clip(frame, empty, mode="metric"), args.repeats)})
    df = pd.DataFrame(rows)
    df["extra_s"] = df["with_s"] - df["without_s"]
    print_table(df)
    for size, part in df.groupby("size"):
        print(f"median per {size} frame: {np.median(part['extra_s']):.3f} s more with the dash standards "
              f"({np.median(part['with_s']):.3f} s against {np.median(part['without_s']):.3f} s); broken lines "
              f"found on {(part['dashes'] != '').sum()} of {len(part)}")


if __name__ == "__main__":
    main()
