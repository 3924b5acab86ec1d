"""Detection average precision at IoU 0.5, VOC all-point interpolation, class-agnostic."""

from __future__ import annotations

import numpy as np

from topview.track.matching import iou_matrix


def average_precision(gt_frame: np.ndarray, gt_xyxy: np.ndarray, det_frame: np.ndarray, det_xyxy: np.ndarray,
                      det_score: np.ndarray, iou_threshold: float = 0.5,
                      frames: np.ndarray | None = None) -> dict[str, float]:
    """AP of detections against ground-truth boxes, greedy matching by score within each frame.

    Args:
        frames: evaluate only these frames (default: every frame that has either).
    Returns:
        ``ap``, ``recall`` (at the lowest score kept), ``precision`` there, and the counts.
    """
    gt_frame, det_frame = np.asarray(gt_frame), np.asarray(det_frame)
    gt_xyxy = np.asarray(gt_xyxy, dtype=float).reshape(-1, 4)
    det_xyxy = np.asarray(det_xyxy, dtype=float).reshape(-1, 4)
    det_score = np.asarray(det_score, dtype=float)
    if frames is not None:
        g, d = np.isin(gt_frame, frames), np.isin(det_frame, frames)
        gt_frame, gt_xyxy = gt_frame[g], gt_xyxy[g]
        det_frame, det_xyxy, det_score = det_frame[d], det_xyxy[d], det_score[d]
    n_gt = len(gt_frame)
    is_tp = np.zeros(len(det_frame), dtype=bool)
    for f in np.unique(det_frame):  # per frame: matching is a greedy sequential process
        di = np.flatnonzero(det_frame == f)
        gi = np.flatnonzero(gt_frame == f)
        if not len(gi):
            continue
        di = di[np.argsort(-det_score[di], kind="stable")]
        iou = iou_matrix(det_xyxy[di], gt_xyxy[gi])
        taken = np.zeros(len(gi), dtype=bool)
        for k in range(len(di)):
            cand = np.where(taken, -1.0, iou[k])
            j = int(cand.argmax())
            if cand[j] >= iou_threshold:
                taken[j] = True
                is_tp[di[k]] = True
    order = np.argsort(-det_score, kind="stable")
    tp = np.cumsum(is_tp[order])
    fp = np.cumsum(~is_tp[order])
    if n_gt == 0:
        return {"ap": float("nan"), "recall": float("nan"), "precision": 0.0 if len(order) else float("nan"),
                "num_gt": 0, "num_det": int(len(order)), "tp": 0}
    recall = tp / n_gt
    precision = tp / np.maximum(tp + fp, 1)
    # All-point interpolation: precision envelope, integrated over recall.
    mrec = np.concatenate([[0.0], recall, [1.0]])
    mpre = np.concatenate([[1.0], precision, [0.0]])
    mpre = np.maximum.accumulate(mpre[::-1])[::-1]
    ap = float(np.sum((mrec[1:] - mrec[:-1]) * mpre[1:]))
    return {"ap": ap, "recall": float(recall[-1]) if len(recall) else 0.0,
            "precision": float(precision[-1]) if len(precision) else 0.0,
            "num_gt": int(n_gt), "num_det": int(len(order)), "tp": int(tp[-1]) if len(tp) else 0}
