"""Matched instance metrics on dense masks: how well the queries reproduce the curves of a batch.

Queries are matched one-to-one to ground-truth curves (Hungarian, scipy) by IoU of the binary
masks (sigmoid > 0.5) over all valid views together (masks only, so the class is judged after
matching, not used for it). ``mask_iou`` is the mean IoU over ground-truth curves (0 for an unmatched curve);
``class_acc`` the fraction of curves whose matched query's argmax class is the true class.
"""

from __future__ import annotations

import torch
from scipy.optimize import linear_sum_assignment


@torch.no_grad()
def matched_metrics(model, out, batch: dict) -> dict:
    H, W = out.size
    ious, hits, total = [], 0, 0
    for b in range(out.images.shape[0]):
        vv = batch["view_valid"][b].nonzero()[:, 0]
        g_ok = batch["curve_valid"][b]
        gt_cls = batch["curve_types"][b][g_ok]
        G = gt_cls.numel()
        if G == 0:
            continue
        emb = model.pixel_embedding(out, b, vv)
        logits = torch.einsum("qe,vehw->qvhw", out.mask_embed[b], emb)[..., :H, :W]
        pred = (logits > 0).flatten(1).float()                                # (Q, N)
        gt = batch["curve_masks"][b][vv][:, g_ok].permute(1, 0, 2, 3).flatten(1).float()  # (G, N)
        inter = pred @ gt.T
        union = pred.sum(1)[:, None] + gt.sum(1)[None] - inter
        iou = inter / union.clamp_min(1)
        qi, gi = linear_sum_assignment((-iou).cpu().numpy())
        per_curve = torch.zeros(G)
        per_curve[gi] = iou[qi, gi].cpu()
        ious.append(per_curve)
        hits += int((out.class_logits[b][qi].argmax(-1) == gt_cls[gi]).sum())
        total += G
    iou = torch.cat(ious).mean().item() if ious else float("nan")
    return {"mask_iou": iou, "class_acc": hits / total if total else float("nan")}
