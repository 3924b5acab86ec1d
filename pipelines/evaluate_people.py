"""How many of the people in JamCam frames reach ``tracks.parquet``: the pipeline's person observations at 12
frames whose people were judged by eye, the recall the 2-metre proximity counts rest on.

No JamCam ground truth boxes people (the labelled clips annotate vehicles only), so the truth here is pooled, as
in TREC: every person box that any of three detectors gives at score >= 0.1 (YOLOX-Nano at its export's 416 and
at 704x576, YOLOv8n) on frames 60 and 180 of the ten busiest real clips was merged (IoU >= 0.3) into 160
candidates, and each was judged by eye on the frame enlarged 3x (``data/jamcam_people_judged.csv``: person, not a
person, unsure, or a second box on a person another candidate boxes); people about 12 px tall or more that no
detector boxed were counted per frame (``data/jamcam_people_frames.csv``). One developer's judgement of blurred
352x288 frames: read the recall to a few points, and the "unsure" candidates as its error bar.

Each clip runs through the whole pipeline as ``topview run`` does; a person observation at a judged frame matches
a candidate one to one (Hungarian on IoU, at least 0.3, the IoU the candidates were merged at).

    python pipelines/evaluate_people.py [--manifest data_manifest.yaml] [--data ../shared/data]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

from topview.track.matching import assign, containment, iou_matrix

HERE = Path(__file__).resolve().parent
JUDGED = HERE / "data" / "jamcam_people_judged.csv"
FRAMES = HERE / "data" / "jamcam_people_frames.csv"
MATCH_IOU = 0.3  # as the candidates were merged: a track box is its Kalman filter's, not the detector's


def person_observations(clip: Path, manifest: Path, out: Path) -> pd.DataFrame:
    """The person rows of ``tracks.parquet`` of ``clip`` as the pipeline writes it."""
    from topview.cli import main as cli

    if cli(["run", str(clip), "--manifest", str(manifest), "--out", str(out), "--no-rerun", "-q"]) != 0:
        raise RuntimeError(f"{clip}: the pipeline failed")
    tracks = pd.read_parquet(next(out.glob(f"*/{clip.stem}/tracks.parquet")))
    return tracks[tracks["class"] == "person"]


def overlapping(people: pd.DataFrame, inside: float = 0.6) -> np.ndarray:
    """Which person boxes have another box of the same frame covering ``inside`` of the smaller of the two: two
    tracks on one person (a second, partial box) look like this, and so do people walking one behind another, so
    it bounds the duplicates from above. A duplicate pairs a person with itself in the 2-metre counts. One
    self-join on the frame, not a loop over frames."""
    rows = people[["frame", "x1", "y1", "x2", "y2"]].reset_index(drop=True).rename_axis("row").reset_index()
    pairs = rows.merge(rows, on="frame", suffixes=("_a", "_b"))
    pairs = pairs[pairs["row_a"] != pairs["row_b"]]
    boxes = [pairs[[f"{c}_{s}" for c in ("x1", "y1", "x2", "y2")]].to_numpy(float) for s in "ab"]
    hit = pairs.loc[containment(*boxes) >= inside, "row_a"].unique()
    return np.isin(np.arange(len(rows)), hit)


def score_frame(ours: pd.DataFrame, judged: pd.DataFrame) -> dict:
    """Our boxes of one frame against its judged candidates: which candidates they find, and what is left."""
    labels = judged["label"].to_numpy()
    iou = iou_matrix(ours[["x1", "y1", "x2", "y2"]].to_numpy(float), judged[["x1", "y1", "x2", "y2"]].to_numpy(float))
    pairs, _, _ = assign(1 - iou, 1 - MATCH_IOU)
    found = np.zeros(len(judged), bool)
    found[pairs[:, 1]] = True
    unmatched = len(ours) - len(pairs)
    return {"people": int((labels == "person").sum()), "found": int((found & (labels == "person")).sum()),
            "unsure": int((labels == "unsure").sum()), "unsure_found": int((found & (labels == "unsure")).sum()),
            "not_people_found": int((found & (labels == "not_person")).sum()), "unjudged_boxes": unmatched,
            "overlapping": int(overlapping(ours.assign(frame=0)).sum())}  # one frame


def evaluate(manifest: Path, data: Path) -> tuple[pd.DataFrame, dict]:
    """The judged frames' table, and over every frame of the clips the person boxes and how many overlap."""
    judged, frames = pd.read_csv(JUDGED), pd.read_csv(FRAMES)
    rows, every = [], {"person boxes": 0, "overlapping": 0}
    with tempfile.TemporaryDirectory() as tmp:
        for clip, clip_frames in frames.groupby("clip", sort=True):
            people = person_observations(data / clip, manifest, Path(tmp))
            for f in clip_frames.itertuples():
                row = score_frame(people[people["frame"] == f.frame],
                                  judged[(judged["clip"] == clip) & (judged["frame"] == f.frame)])
                rows.append({"clip": Path(clip).stem[-11:], "frame": f.frame, **row,
                             "without_a_box": f.people_without_a_box})
            every["person boxes"] += len(people)
            every["overlapping"] += int(overlapping(people).sum())
    return pd.DataFrame(rows), every


def summary(table: pd.DataFrame) -> pd.DataFrame:
    t = table.sum(numeric_only=True)
    people, found = t["people"], t["found"]
    unknown = t["unsure_found"] + t["unjudged_boxes"]  # boxes on unsure candidates, or on no candidate at all
    chosen = found + t["not_people_found"] + unknown
    return pd.DataFrame([{
        "people (judged)": int(people), "found": int(found),
        "recall of the judged": found / people,
        "recall with the unboxed": found / (people + t["without_a_box"]),
        "recall, unsure as people": (found + t["unsure_found"]) / (people + t["unsure"]),
        "not people found": int(t["not_people_found"]),
        "precision (unknown boxes wrong)": found / max(chosen, 1),
        "precision (unknown boxes right)": (found + unknown) / max(chosen, 1),
        "boxes matching no candidate": int(t["unjudged_boxes"]),
        "boxes overlapping another": int(t["overlapping"])}])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--manifest", type=Path, default=HERE.parent / "data_manifest.yaml")
    ap.add_argument("--data", type=Path, default=HERE.parent.parent / "shared/data")
    args = ap.parse_args()
    table, every = evaluate(args.manifest, args.data)
    with pd.option_context("display.width", 200, "display.float_format", "{:.3f}".format):
        print("== People at 12 judged JamCam frames: the pipeline's person observations against the pooled, "
              "judged candidates ==")
        print(table.to_string(index=False))
        print(summary(table).T.to_string(header=False))
        print(f"every frame of the 10 clips: {every['person boxes']} person observations, "
              f"{every['overlapping'] / max(every['person boxes'], 1):.1%} with 60% of the smaller box inside "
              "another person's (second boxes on one person, and people one behind another)")


if __name__ == "__main__":
    main()
