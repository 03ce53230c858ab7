"""Point-set curve metrics: accuracy, completeness, precision, recall, F-score (numpy / scipy).

Given prediction samples P and ground-truth samples G (both (N, 3), evaluation frame):

- accuracy = mean over p in P of min_g |p - g| (how far the prediction is from the truth);
- completeness = mean over g in G of min_p |g - p| (how much of the truth is covered);
- chamfer = accuracy + completeness (the sum, as EMAP's and CurveGaussian's scripts report it);
- precision@tau = fraction of P within tau of G (distance < tau), recall@tau = fraction of G within
  tau of P, F@tau = 2 P R / (P + R) (0 when both are 0);
- IoU@tau = min(cp, cg) / (|P| + |G| - max(cp, cg)), cp and cg the counts of P and G within tau
  (EMAP's definition, ``src/eval/eval_util.py``; 0 when both sets are empty).

Distances are Euclidean (not squared). Reported in mm of the evaluation frame (1 mm = 1e-3).
An empty prediction has no accuracy (None), precision 0, recall 0 and F 0; completeness is None.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

MM = 1e-3
DEFAULT_THRESHOLDS_MM = (5.0, 10.0, 20.0, 30.0)


def nearest_distances(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """For each point of ``src`` (N, 3), the distance to the nearest point of ``dst`` (M, 3), (N,).

    Infinite when ``dst`` is empty.
    """
    if len(src) == 0:
        return np.zeros(0)
    if len(dst) == 0:
        return np.full(len(src), np.inf)
    return cKDTree(dst).query(src, k=1)[0]


def _key(tau_mm: float) -> str:
    return f"{tau_mm:g}"


def point_metrics(pred: np.ndarray, gt: np.ndarray, thresholds_mm=DEFAULT_THRESHOLDS_MM) -> dict:
    """All metrics of prediction samples ``pred`` (N, 3) against ``gt`` (M, 3), evaluation frame.

    Returns ``accuracy_mm``, ``completeness_mm``, ``chamfer_mm`` (None where undefined) and dicts
    ``precision``, ``recall``, ``fscore`` keyed by threshold in mm (as text, e.g. "10").
    """
    d_pred = nearest_distances(pred, gt)  # prediction -> GT
    d_gt = nearest_distances(gt, pred)    # GT -> prediction
    acc = float(d_pred.mean()) / MM if len(pred) and len(gt) else None
    comp = float(d_gt.mean()) / MM if len(pred) and len(gt) else None
    out = {"accuracy_mm": acc, "completeness_mm": comp,
           "chamfer_mm": None if acc is None else acc + comp,
           "precision": {}, "recall": {}, "fscore": {}, "iou": {}}
    for tau_mm in thresholds_mm:
        tau = tau_mm * MM
        p = float((d_pred < tau).mean()) if len(pred) else 0.0
        r = float((d_gt < tau).mean()) if len(gt) else 0.0
        k = _key(tau_mm)
        out["precision"][k], out["recall"][k] = p, r
        out["fscore"][k] = 2 * p * r / (p + r) if p + r > 0 else 0.0
        cp, cg = int((d_pred < tau).sum()), int((d_gt < tau).sum())
        union = len(pred) + len(gt) - max(cp, cg)
        out["iou"][k] = min(cp, cg) / union if union else 0.0
    return out
