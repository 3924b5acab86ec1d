"""Run roboflow ``trackers`` ByteTrack on saved detections (the peer we compare against).

Runs in its own virtual environment (``trackers`` pulls the GUI opencv-python, so it is never our dependency):

    python pipelines/peer_bytetrack.py DETS.npz OUT.txt [--activation 0.4 --high 0.4]

DETS.npz holds ``frame`` (0-based), ``xyxy``, ``score``, ``class_id``, ``num_frames``, ``fps``.
Writes MOT rows ``frame,id,x,y,w,h,score,-1,-1,-1`` (1-based frames).
"""

import argparse

import numpy as np
import supervision as sv
from trackers import ByteTrackTracker


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("dets")
    ap.add_argument("out")
    ap.add_argument("--activation", type=float, default=None)
    ap.add_argument("--high", type=float, default=None)
    args = ap.parse_args()
    d = np.load(args.dets)
    kwargs = {"frame_rate": float(d["fps"])}
    if args.activation is not None:
        kwargs["track_activation_threshold"] = args.activation
    if args.high is not None:
        kwargs["high_conf_det_threshold"] = args.high
    tracker = ByteTrackTracker(**kwargs)
    rows = []
    for f in range(int(d["num_frames"])):
        sel = d["frame"] == f
        dets = sv.Detections(xyxy=d["xyxy"][sel].astype(np.float32), confidence=d["score"][sel].astype(np.float32),
                             class_id=d["class_id"][sel].astype(int))
        out = tracker.update(dets)
        for (x1, y1, x2, y2), tid, s in zip(out.xyxy, out.tracker_id, out.confidence):
            if tid is not None and tid >= 0:
                rows.append(f"{f + 1},{int(tid) + 1},{x1:.2f},{y1:.2f},{x2 - x1:.2f},{y2 - y1:.2f},{s:.3f},-1,-1,-1")
    with open(args.out, "w") as fh:
        fh.write("\n".join(rows) + ("\n" if rows else ""))


if __name__ == "__main__":
    main()
