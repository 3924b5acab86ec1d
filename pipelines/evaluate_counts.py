"""Road users counted per class, as the day report gives them (``cameras.csv``'s ``cars_observed`` ...), against
the vehicle tracks the annotators drew on the labelled JamCam clips (real footage, human labels).

Each annotated clip runs through ``topview run`` and the day's ``topview report`` as a night would (detector,
tracker, geometry, the analytics' cleaning, which stitches a road user's fragments into one); the count of a class
is then the report's. The annotators' types map onto ours as ``topview.classes.ANNOTATION_TYPE_TO_CLASS`` says (a
van is a car), a track taking its most frequent type. The detector calls some of the annotators' trucks cars
or buses, so the classes differ more than the totals: read the vehicles' total first. The annotations hold no
people or bicycles.

    python pipelines/evaluate_counts.py [--data ../shared/data/jamcam_labelled] [--manifest data_manifest.yaml]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import pandas as pd

from topview.analytics.counts import OBSERVED_FIELDS
from topview.classes import ANNOTATION_TYPE_TO_CLASS
from topview.evaluation.labelled import annotated_runs
from topview.io.video import start_time_from_name

HERE = Path(__file__).resolve().parent
VEHICLE_CLASSES = ("car", "bus", "truck", "motorcycle")


def annotated_counts(attrs_csv: Path) -> pd.Series:
    """Class -> annotated tracks, each track of its most frequent type."""
    boxes = pd.read_csv(attrs_csv)
    types = boxes.groupby("id")["type"].agg(lambda t: t.mode().iloc[0])
    return types.map(ANNOTATION_TYPE_TO_CLASS).value_counts()


def evaluate(data: Path, manifest: Path) -> pd.DataFrame:
    """A row per clip and vehicle class (and the vehicles' total): annotated tracks, counted road users."""
    from topview.cli import main as cli

    truth, days = {}, set()
    with tempfile.TemporaryDirectory() as tmp:
        for video, attrs, _ in annotated_runs(data, manifest, f"{tmp}/runs"):
            camera = video.stem.rsplit("_", 1)[-1]
            truth[camera] = annotated_counts(attrs)
            days.add(start_time_from_name(video.stem).date())
        counted = []
        for day in sorted(days):
            if cli(["report", "--manifest", str(manifest), "--date", f"{day}", "--out", f"{tmp}/rep",
                    "--runs", f"{tmp}/runs"]):
                raise RuntimeError(f"topview report failed for {day}")
            counted.append(pd.read_csv(Path(tmp) / "rep" / f"{day}" / "cameras.csv", dtype={"camera_id": str}))
    cameras = pd.concat(counted).set_index("camera_id")
    rows = []
    for camera, annotated in truth.items():
        ours = {cls: int(cameras.loc[camera, OBSERVED_FIELDS[cls]]) for cls in VEHICLE_CLASSES}
        for cls in VEHICLE_CLASSES:
            rows.append({"clip": camera, "class": cls, "annotated": int(annotated.get(cls, 0)), "counted": ours[cls]})
        rows.append({"clip": camera, "class": "vehicles", "annotated": int(annotated.sum()),
                     "counted": sum(ours.values())})
    table = pd.DataFrame(rows)
    table["counted_over_annotated"] = table["counted"] / table["annotated"].where(table["annotated"] > 0)
    return table


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, default=HERE.parent.parent / "shared/data/jamcam_labelled")
    ap.add_argument("--manifest", type=Path, default=HERE.parent / "data_manifest.yaml")
    args = ap.parse_args()
    table = evaluate(args.data, args.manifest)
    print("\n== Road users counted per class (the day report's) against the annotated tracks ==")
    with pd.option_context("display.float_format", "{:.2f}".format):
        print(table.to_string(index=False))
    total = table[table["class"] == "vehicles"][["annotated", "counted"]].sum()
    print(f"vehicles over the clips: {total['counted']} counted against {total['annotated']} annotated "
          f"({total['counted'] / total['annotated']:.2f}x)")


if __name__ == "__main__":
    main()
