"""MOTA, IDF1, HOTA and ID switches via trackeval (motmetrics 1.4.0 breaks on NumPy 2)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from topview.track.matching import iou_matrix


def _sequence_data(gt: pd.DataFrame, pred: pd.DataFrame, num_frames: int) -> dict:
    """trackeval's per-sequence dict: ids made contiguous, IoU similarity per frame."""
    gt_ids = {v: i for i, v in enumerate(np.unique(gt["track_id"]))}
    pr_ids = {v: i for i, v in enumerate(np.unique(pred["track_id"]))}
    g_by_f = {f: d for f, d in gt.groupby("frame")}
    p_by_f = {f: d for f, d in pred.groupby("frame")}
    data = {"num_timesteps": num_frames, "num_gt_ids": len(gt_ids), "num_tracker_ids": len(pr_ids),
            "num_gt_dets": len(gt), "num_tracker_dets": len(pred), "gt_ids": [], "tracker_ids": [],
            "similarity_scores": []}
    cols = ["x1", "y1", "x2", "y2"]
    for f in range(num_frames):
        g = g_by_f.get(f, gt.iloc[:0])
        p = p_by_f.get(f, pred.iloc[:0])
        data["gt_ids"].append(g["track_id"].map(gt_ids).to_numpy(int))
        data["tracker_ids"].append(p["track_id"].map(pr_ids).to_numpy(int))
        data["similarity_scores"].append(iou_matrix(g[cols].to_numpy(), p[cols].to_numpy()))
    return data


def mot_metrics(gt: pd.DataFrame, pred: pd.DataFrame, num_frames: int) -> dict:
    """Per-sequence raw trackeval results (for combining) and headline numbers.

    Both tables need ``frame`` (0-based), ``track_id`` and ``x1, y1, x2, y2``.
    """
    from trackeval.metrics import CLEAR, HOTA, Identity  # lazy: evaluation-only dependency

    data = _sequence_data(gt, pred, num_frames)
    quiet = {"PRINT_CONFIG": False}
    raw = {"HOTA": HOTA(quiet).eval_sequence(data), "CLEAR": CLEAR(quiet).eval_sequence(data),
           "Identity": Identity(quiet).eval_sequence(data)}
    return {"raw": raw, **headline(raw)}


def headline(raw: dict) -> dict:
    hota = raw["HOTA"]["HOTA"]
    return {"MOTA": float(raw["CLEAR"]["MOTA"]), "IDF1": float(raw["Identity"]["IDF1"]),
            "HOTA": float(np.mean(hota)) if np.ndim(hota) else float(hota),
            "IDSW": int(raw["CLEAR"]["IDSW"]), "FP": int(raw["CLEAR"]["CLR_FP"]),
            "FN": int(raw["CLEAR"]["CLR_FN"]), "GT": int(raw["CLEAR"]["CLR_TP"] + raw["CLEAR"]["CLR_FN"])}


def combine(raws: list[dict]) -> dict:
    """Overall figures over several sequences (trackeval's own combination, not an average of ratios)."""
    from trackeval.metrics import CLEAR, HOTA, Identity

    seqs = {str(i): r for i, r in enumerate(raws)}
    out = {}
    quiet = {"PRINT_CONFIG": False}
    for name, metric in (("HOTA", HOTA(quiet)), ("CLEAR", CLEAR(quiet)), ("Identity", Identity(quiet))):
        out[name] = metric.combine_sequences({k: v[name] for k, v in seqs.items()})
    return headline(out)
