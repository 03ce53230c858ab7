"""IoU@tau as EMAP's ABC-NEF script defines it (docs/fit_eval.md, "Compared with the ABC-NEF protocol")."""

from __future__ import annotations

import numpy as np
import pytest

from wireframe100k.eval import point_metrics
from wireframe100k.eval.evaluate import mean_row


def test_iou_counts_like_emap():
    gt = np.array([[0.0, 0, 0], [1.0, 0, 0], [2.0, 0, 0]])
    pred = np.array([[0.004, 0, 0], [0.006, 0, 0]])  # one within 5 mm of the GT; GT: one within 5 mm
    m = point_metrics(pred, gt, (5.0, 10.0))
    # cp = 1, cg = 1 at 5 mm: 1 / (2 + 3 - 1); at 10 mm cp = 2, cg = 1: 1 / (2 + 3 - 2)
    assert m["iou"]["5"] == pytest.approx(1 / 4) and m["iou"]["10"] == pytest.approx(1 / 3)
    assert point_metrics(np.zeros((0, 3)), gt, (5.0,))["iou"]["5"] == 0.0
    assert point_metrics(gt, gt, (5.0,))["iou"]["5"] == 1.0
    row = {"model_id": "a", **m, "n_curves_pred": 1, "n_curves_gt": 1, "n_curves_rel_error": 0.0,
           "n_curves_gt_left_out": 0}
    assert mean_row([row, row])["iou"]["5"] == pytest.approx(1 / 4)
