"""How well the stationary flag of our observations agrees with annotators' stopped / parked flags.

Our boxes are matched to the annotated ones frame by frame (IoU >= 0.5, greedily by IoU, one to one), and the
flags compared on the matched pairs: the share the annotators flagged, the share we flagged, accuracy beside the
majority-class baseline (always saying the commoner state), and precision, recall and F1 of "stopped".
"""

from __future__ import annotations

import numpy as np
import pandas as pd


def read_cvat_attributes(path) -> pd.DataFrame:
    """An ``mot_gt/<stem>_attrs.csv`` of the labelled JamCam clips as (frame 0-based, gt_id, x1..y2, stopped):
    stopped is the annotators' ``stopped`` or ``parked``."""
    a = pd.read_csv(path)
    return pd.DataFrame({"frame": a["frame"].to_numpy() - 1, "gt_id": a["id"].to_numpy(),
                         "x1": a["x"].to_numpy(float), "y1": a["y"].to_numpy(float),
                         "x2": (a["x"] + a["w"]).to_numpy(float), "y2": (a["y"] + a["h"]).to_numpy(float),
                         "stopped": (a["stopped"].astype(bool) | a["parked"].astype(bool)).to_numpy()})


def match_boxes(ours: pd.DataFrame, truth: pd.DataFrame, min_iou: float = 0.5) -> pd.DataFrame:
    """One row per matched pair: ``ours`` columns (suffix ``_ours`` where both have them) and ``truth``'s, with
    ``iou``. One merge on the frame, then the best-IoU pair first, each box used once."""
    a, b = ours.reset_index(drop=True), truth.reset_index(drop=True)
    pairs = a.reset_index(names="i").merge(b.reset_index(names="j"), on="frame", suffixes=("_ours", ""))
    iw = (np.minimum(pairs["x2_ours"], pairs["x2"]) - np.maximum(pairs["x1_ours"], pairs["x1"])).clip(lower=0)
    ih = (np.minimum(pairs["y2_ours"], pairs["y2"]) - np.maximum(pairs["y1_ours"], pairs["y1"])).clip(lower=0)
    inter = iw * ih
    union = ((pairs["x2_ours"] - pairs["x1_ours"]) * (pairs["y2_ours"] - pairs["y1_ours"])
             + (pairs["x2"] - pairs["x1"]) * (pairs["y2"] - pairs["y1"]) - inter)
    pairs["iou"] = inter / union.where(union > 0)
    pairs = pairs[pairs["iou"] >= min_iou].sort_values("iou", ascending=False, kind="stable")
    return pairs.drop_duplicates("i").drop_duplicates("j").drop(columns=["i", "j"]).reset_index(drop=True)


def flag_agreement(truth_flag, our_flag) -> dict:
    """Counts and scores of a boolean flag against the truth's."""
    y, p = np.asarray(truth_flag, bool), np.asarray(our_flag, bool)
    tp, fp, fn = int((y & p).sum()), int((~y & p).sum()), int((y & ~p).sum())
    tn = len(y) - tp - fp - fn
    n = max(len(y), 1)
    return {"pairs": len(y), "truth_share": float(y.mean()) if len(y) else np.nan,
            "our_share": float(p.mean()) if len(y) else np.nan, "accuracy": (tp + tn) / n,
            "majority_accuracy": max(y.mean(), 1 - y.mean()) if len(y) else np.nan,
            "precision": tp / (tp + fp) if tp + fp else np.nan, "recall": tp / (tp + fn) if tp + fn else np.nan,
            "f1": 2 * tp / (2 * tp + fp + fn) if tp + fp + fn else np.nan, "tp": tp, "fp": fp, "fn": fn, "tn": tn}


def threshold_sweep(pairs: pd.DataFrame, thresholds_mps) -> pd.DataFrame:
    """F1 and accuracy of ``speed < threshold`` (unknown speed: moving) per clip and pooled, one row a threshold.

    ``pairs``: matched pairs with ``clip``, ``stopped`` (truth) and ``speed_mps`` (ours). Columns
    ``(clip, f1)``, ``(clip, accuracy)`` with ``clip`` each clip and ``"all"``.
    """
    speed, stopped = pairs["speed_mps"].to_numpy(float), pairs["stopped"].to_numpy(bool)
    groups = [("all", np.ones(len(pairs), bool))] + [(c, (pairs["clip"] == c).to_numpy())
                                                     for c in sorted(pairs["clip"].unique())]
    rows = []
    for thr in thresholds_mps:
        flag = np.nan_to_num(speed, nan=np.inf) < thr
        row = {}
        for name, m in groups:
            a = flag_agreement(stopped[m], flag[m])
            row[(name, "f1")], row[(name, "accuracy")] = a["f1"], a["accuracy"]
        rows.append(row)
    out = pd.DataFrame(rows, index=pd.Index([float(t) for t in thresholds_mps], name="threshold_mps"))
    out.columns = pd.MultiIndex.from_tuples(out.columns)
    return out


def leave_one_clip_out(sweep: pd.DataFrame, score: str = "f1") -> pd.DataFrame:
    """For each clip, the threshold that scores best on the other clips, and what it scores on this one: how well
    a threshold chosen on some footage carries to other footage (with two clips, each picks for the other)."""
    clips = [c for c in dict.fromkeys(k[0] for k in sweep.columns) if c != "all"]
    rows = []
    for held in clips:
        others = sweep[[(c, score) for c in clips if c != held]].mean(axis=1)
        best = float(others.idxmax())
        rows.append({"held_out": held, "threshold_mps": best, f"{score}_others": float(others.max()),
                     f"{score}_held_out": float(sweep.loc[best, (held, score)]),
                     "accuracy_held_out": float(sweep.loc[best, (held, "accuracy")])})
    return pd.DataFrame(rows).set_index("held_out")
