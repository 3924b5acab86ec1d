"""What the focal-length stability check costs: the metric calibration of a frame with it, against the check
alone (three more line estimates on resampled copies, ``topview/camera/stability.py``), on the real JamCam clips'
backgrounds and BrnoCompSpeed's stills, and what it finds on each.

    python benchmarks/bench_stability.py [--data ../shared/data] [--repeats 3]

No tracks are given: the calibration's own cost, not that of the box fits.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from bench_lens import best_of, data_and_repeats, print_table, real_frames


def main() -> None:
    args = data_and_repeats(__doc__)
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
