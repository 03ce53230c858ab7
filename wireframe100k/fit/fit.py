"""Fit parametric curves to one model's multi-view instance masks: lift, initialise, refine.

``fit_model(model_data, masks="gt", settings) -> CurvesDocument`` is the one call: ``masks`` is
``"gt"`` (the ground-truth instance pixels of the model's views, no classes: types are chosen by
BIC), a prediction folder ``PRED_DIR`` (``PRED_DIR/<model_id>/vNNN.curves.npz`` and
``instances.json``, CONTRACTS.md), or a ``Predictions`` object. ``fit`` does the same and also
returns timings per phase and lifting statistics.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from .. import layout
from ..curves import CURVE_CLASS_IDS, CurvesDocument
from ..errors import WireframeError
from ..recipe import model_rng
from .init import candidates
from .lift import ViewInput, lift_views
from .refine import refine
from .settings import FitSettings
from .snap import snap_endpoints


@dataclass
class Predictions:
    """A model's predicted instance masks: {view index: (yx (N, 2), ids (N,))}, and per instance id
    its class (``line`` / ``ellipse`` / ``bezier``) and score."""

    views: dict[int, tuple[np.ndarray, np.ndarray]]
    classes: dict[int, str] = field(default_factory=dict)
    scores: dict[int, float] = field(default_factory=dict)


def load_predictions(pred_dir, model_id: str) -> Predictions:
    """Read ``pred_dir/<model_id>/vNNN.curves.npz`` and ``instances.json``; ``WireframeError``
    (stage fit) naming the file when one is missing or malformed."""
    d = Path(pred_dir) / model_id
    if not d.is_dir():
        raise WireframeError(f"no predictions for model {model_id!r} (folder missing)", path=d, stage="fit")
    views = {}
    for p in sorted(d.glob("v*.curves.npz")):
        stem = p.name.split(".", 1)[0]
        if stem[1:].isdigit():
            try:
                views[int(stem[1:])] = layout.read_curve_pixels(p)
            except layout.LayoutError as e:
                raise WireframeError(str(e), stage="fit") from None
    if not views:
        raise WireframeError("no vNNN.curves.npz files", path=d, stage="fit")
    path = d / "instances.json"
    try:
        raw = json.loads(path.read_text())["instances"]
        classes = {int(r["id"]): str(r["class"]) for r in raw}
        scores = {int(r["id"]): float(r.get("score", 1.0)) for r in raw}
    except FileNotFoundError:
        raise WireframeError("missing", path=path, stage="fit") from None
    except (json.JSONDecodeError, KeyError, TypeError, ValueError) as e:
        raise WireframeError(f"expected {{'instances': [{{'id', 'class', 'score'}}, ...]}} ({e})",
                             path=path, stage="fit") from None
    bad = sorted({c for c in classes.values() if c not in CURVE_CLASS_IDS})
    if bad:
        raise WireframeError(f"unknown class {bad[0]!r} (expected one of {sorted(CURVE_CLASS_IDS)})",
                             path=path, stage="fit")
    return Predictions(views=views, classes=classes, scores=scores)


@dataclass
class FitResult:
    document: CurvesDocument
    timings: dict[str, float]   # seconds: lift, init, refine, total
    stats: dict                 # lifting counts, instances seen / fitted / skipped (id, reason), loss terms


def _inputs(model_data, masks, s: FitSettings):
    if isinstance(masks, str) and masks == "gt":
        return [ViewInput(v.index, v.depth, v.fg, v.camera, v.yx, v.ids) for v in model_data.views], {}
    pred = masks if isinstance(masks, Predictions) else load_predictions(masks, model_data.model_id)
    keep = {i for i, sc in pred.scores.items() if sc >= s.min_score} if pred.scores else None
    views = []
    for v in model_data.views:
        if v.index not in pred.views:
            continue
        yx, ids = pred.views[v.index]
        ids = np.asarray(ids).astype(np.int64)
        sel = np.isin(ids, sorted(keep)) if keep is not None else np.ones(len(ids), bool)
        views.append(ViewInput(v.index, v.depth, v.fg, v.camera, np.asarray(yx)[sel], ids[sel]))
    if not views:
        raise WireframeError(f"model {model_data.model_id!r}: the predictions cover none of its views "
                             f"(predicted views {sorted(pred.views)[:8]})", stage="fit")
    return views, pred.classes


def fit(model_data, masks="gt", settings: FitSettings = FitSettings(),
        rng: np.random.Generator | None = None) -> FitResult:
    """Fit curves to ``model_data`` (a ``data.ModelData``): see the module docstring."""
    s = settings
    rng = model_rng(s.seed, model_data.model_id, "fit") if rng is None else rng
    t_start = time.perf_counter()
    views, classes = _inputs(model_data, masks, s)
    lifted = lift_views(views, s)
    t_lift = time.perf_counter()
    curves, insts, skipped = [], [], []
    for cid, inst in sorted(lifted.instances.items()):
        if len(inst.voxels) < s.min_points:
            skipped.append({"id": int(cid), "reason": f"{len(inst.voxels)} lifted points (min_points "
                                                      f"{s.min_points})"})
            continue
        cls = classes.get(cid)
        try:
            cands = candidates(inst.voxels, lifted.unit, s, rng, cls)
        except (ValueError, IndexError, ArithmeticError, np.linalg.LinAlgError) as e:
            # numerical trouble on odd points: report this instance and fit the others
            skipped.append({"id": int(cid), "reason": f"fit failed ({type(e).__name__}: {e})"})
            continue
        if cands:
            curves.append(replace(cands[0].curve, id=cid))
            insts.append(inst)
        else:
            skipped.append({"id": int(cid), "reason": f"no {cls or 'curve'} fits its {len(inst.voxels)} "
                                                      "lifted points (all in one place, or not of that shape)"})
    t_init = time.perf_counter()
    info = {}
    if s.iterations > 0 and curves:
        curves, info = refine(curves, insts, views, lifted.unit, s)
    if s.snap_final:
        curves = snap_endpoints(curves, s.snap_px * lifted.unit)
    t_end = time.perf_counter()
    masks_name = str(masks) if isinstance(masks, (str, Path)) else "predictions"
    doc = CurvesDocument(model_id=model_data.model_id, curves=curves,
                         source={"kind": "fit", "masks": masks_name, "views": [v.index for v in views]},
                         normalization=dict(model_data.curves.normalization))
    stats = {"lift": lifted.stats, "unit_m": lifted.unit, "instances": len(lifted.instances),
             "fitted": len(curves), "types": {t: sum(c.type == t for c in curves) for t in CURVE_CLASS_IDS},
             "skipped": skipped, **info}
    return FitResult(doc, {"lift": t_lift - t_start, "init": t_init - t_lift, "refine": t_end - t_init,
                           "total": t_end - t_start}, stats)


def fit_model(model_data, masks="gt", settings: FitSettings = FitSettings(),
              rng: np.random.Generator | None = None) -> CurvesDocument:
    """The fitted curves of one model, world frame (see ``fit``)."""
    return fit(model_data, masks, settings, rng).document
