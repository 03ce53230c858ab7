"""The evaluation frame and the point samples of a curve set (numpy only).

Evaluation frame (docs/format.md section 1, the ABC-NEF convention): the ground-truth model's bounding
box scaled so its largest side is 1 and centred at (0.5, 0.5, 0.5); "1 mm" is 1e-3 in this frame.
The box is the bounding box of *all* the ground-truth curves (every B-rep edge, not only the
evaluated sharp ones): for a B-rep it equals the shape's box except where a face bulges beyond its
edges (a sphere), and it needs nothing but ``curves.json``. The same similarity maps the prediction.

Both curve sets are sampled uniformly by arc length at one fixed spacing in this frame (default
1 mm), so every metric weighs a curve by its length whatever its type or parametrisation.
"""

from __future__ import annotations

import numpy as np

from ..curves import Curve, CurvesDocument, curves_bbox, sample_curves
from ..errors import WireframeError

# Which ground-truth curves are evaluated: the same choice as recipe.MaskConfig.curves.
CURVE_SELECTIONS = ("sharp", "non_seam", "all")


def select_curves(doc: CurvesDocument, which: str = "sharp") -> list[Curve]:
    """The curves of ``doc`` that count: ``sharp`` (the ABC-NEF benchmark), ``non_seam`` or ``all``."""
    if which == "sharp":
        return [c for c in doc.curves if c.sharp]
    if which == "non_seam":
        return [c for c in doc.curves if not c.seam]
    if which == "all":
        return list(doc.curves)
    raise ValueError(f"curve selection must be one of {CURVE_SELECTIONS}, got {which!r}")


def eval_frame(gt: CurvesDocument) -> tuple[float, np.ndarray]:
    """Scale ``s`` and translation ``t`` (3,) of p_eval = s * p_world + t, from the GT curves' box."""
    if not gt.curves:
        raise WireframeError(f"ground truth of model {gt.model_id!r} has no curves", stage="eval")
    box = curves_bbox(gt.curves)
    side = float((box[1] - box[0]).max())
    if not side > 0:
        raise WireframeError(f"ground truth of model {gt.model_id!r} has a degenerate bounding box",
                             stage="eval")
    s = 1.0 / side
    return s, 0.5 - s * box.mean(axis=0)


def to_frame(curves, scale: float, translation, rotation=None) -> list[Curve]:
    """Curves under p' = scale * R p + translation (exact, on the curve parameters)."""
    return [c.transformed(scale, rotation, translation) for c in curves]


def sample(curves, spacing: float) -> np.ndarray:
    """Points (N, 3) uniform by arc length, at most ``spacing`` apart on each curve."""
    return sample_curves(curves, spacing)[0]
