"""What the did-the-camera-move check costs per clip (``topview/camera/steady.py``), beside the background the
calibration already decodes (``clip_background``) and a decode of every 5th frame alone, on the real JamCam clips,
and what it finds on each.

    python benchmarks/bench_steady.py [--data ../shared/data] [--repeats 3]
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from bench_lens import best_of, data_and_repeats, print_table


def main() -> None:
    args = data_and_repeats(__doc__)
    from topview.camera.steady import SAMPLE_S, steady_view
    from topview.camera.view import clip_background
    from topview.io.video import ClipReader

    clips = sorted((args.data / "jamcam_clips").glob("*.mp4"))
    clips += sorted((args.data / "jamcam_labelled" / "videos").glob("*.mp4"))
    rows = []
    for clip in clips:
        def decode():
            with ClipReader(clip) as reader:
                return sum(1 for _ in reader.frames(strict=False, stride=round(reader.info.fps * SAMPLE_S)))

        steady = steady_view(clip)
        rows.append({"clip": clip.stem[-17:], "frames": steady.frames, "interrupted": steady.interrupted,
                     "steady_view_s": best_of(lambda: steady_view(clip), args.repeats),
                     "of_it_decoding_s": best_of(decode, args.repeats),
                     "clip_background_s": best_of(lambda: clip_background(clip), args.repeats)})
    df = pd.DataFrame(rows)
    print_table(df)
    print(f"median: steady_view {np.median(df['steady_view_s']):.3f} s a clip (decoding "
          f"{np.median(df['of_it_decoding_s']):.3f} s), clip_background {np.median(df['clip_background_s']):.3f} s; "
          f"interrupted: {int(df['interrupted'].sum())} of {len(df)}")


if __name__ == "__main__":
    main()
