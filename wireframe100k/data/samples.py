"""One training / evaluation sample from a decoded model, in numpy.

A sample is made in two steps, so that its arrays can live anywhere (fresh numpy arrays in
``make_sample``; a pooled shared block, or its place in a batch, in the torch dataset):
``plan_sample`` draws the augmentation and works out the curve instances and every small array,
``fill_sample`` decodes the views straight into the output arrays.

Arrays of a sample with V views of Ho x Wo pixels and Q curve instances (see ``make_sample``):

- ``view_ids`` (V,) int64; ``images`` (V, 3, Ho, Wo) float32 in [0, 1] (or uint8 0-255);
  ``depth`` (V, 1, Ho, Wo) float32 metres; ``fg`` (V, 1, Ho, Wo) float32 {0, 1}; ``K`` (V, 3, 3)
  (updated for the resize and crop) and ``w2c`` (V, 4, 4) float32;
- ``curve_ids`` (Q,) int64: the sorted ids of the curves with at least one pixel in a chosen view
  (after cropping); ``curve_types`` (Q,) int64 (``curves.CURVE_CLASS_IDS``);
- ``curve_pixels`` (N, 4) int64 rows (v, q, y, x): the instance masks in sparse form, sorted;
  ``curve_masks`` (V, Q, Ho, Wo) bool is the dense form of the same (``masks="dense"``);
- ``curve_points`` (Q, P, 3) float32: P points uniform by arc length, world frame, metres;
- ``curve_params`` (Q, D) float32 with ``curve_param_len`` (Q,) int64: each curve's exact
  parameters, zero padded to D = max(13, longest) (``curve_params_vector`` gives the layout;
  ``curve_from_params`` inverts it).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..curves import CURVE_CLASS_IDS, BezierChain, Curve, Ellipse, Line
from ..errors import DataError
from .reader import ModelData
from .transforms import Augment, ViewWarp

MIN_PARAM_DIM = 13  # an ellipse; lines use 6, a Bezier chain of S segments 12 S
_ARC_SAMPLES = 256  # per piece (a full curve or one Bezier segment) for arc-length tabulation


def choose_views(available: list[int], views, view_ids, rng: np.random.Generator) -> list[int]:
    """The view indices of one sample.

    ``view_ids``: an explicit list (evaluation), kept in its order; every one must exist. Otherwise ``views``: an int
    V or an inclusive range (lo, hi) from which V is drawn uniformly; V views are then drawn
    without replacement and sorted. A model with fewer views than V gives all it has.
    """
    if view_ids is not None:
        missing = sorted(set(view_ids) - set(available))
        if missing:
            raise DataError(f"views {missing} not in the model (has {available})")
        return [int(v) for v in view_ids]
    lo, hi = (views, views) if isinstance(views, int) else views
    v = int(rng.integers(lo, hi + 1))
    return sorted(int(i) for i in rng.choice(available, size=min(v, len(available)), replace=False))


def curve_params_vector(c: Curve) -> np.ndarray:
    """The exact parameters of a curve as one flat float64 vector.

    - line (6): p0, p1;
    - ellipse (13): center, normal, major, a, b, t0, t1;
    - bezier (12 S): the (S, 4, 3) control points, flattened row-major.
    """
    if isinstance(c, Line):
        return np.concatenate([c.p0, c.p1])
    if isinstance(c, Ellipse):
        return np.concatenate([c.center, c.normal, c.major, [c.a, c.b, c.t0, c.t1]])
    if isinstance(c, BezierChain):
        return np.asarray(c.segments, dtype=np.float64).reshape(-1)
    raise TypeError(f"unknown curve class {type(c).__name__}")


def curve_from_params(curve_type: int, params, length: int | None = None, curve_id: int = 0) -> Curve:
    """Rebuild a curve from ``curve_types[q]`` and ``curve_params[q, :curve_param_len[q]]``."""
    p = np.asarray(params, dtype=np.float64)[:length]
    if curve_type == CURVE_CLASS_IDS["line"]:
        return Line(id=curve_id, p0=p[0:3], p1=p[3:6])
    if curve_type == CURVE_CLASS_IDS["ellipse"]:
        return Ellipse(id=curve_id, center=p[0:3], normal=p[3:6], major=p[6:9],
                       a=float(p[9]), b=float(p[10]), t0=float(p[11]), t1=float(p[12]))
    if curve_type == CURVE_CLASS_IDS["bezier"]:
        return BezierChain(id=curve_id, segments=p.reshape(-1, 4, 3))
    raise ValueError(f"unknown curve type id {curve_type}")


def _uniform_by_length(pts: np.ndarray, t: np.ndarray, n: int) -> np.ndarray:
    """Parameters of ``n`` points uniform by chord length along the tabulated ``pts`` (K, 3) at ``t``."""
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    return np.interp(np.linspace(0.0, s[-1], n), s, t)


def curve_points(curves: list[Curve], n: int) -> np.ndarray:
    """``n`` points per curve uniform by arc length, end to end: (Q, n, 3) float64. Lines and
    ellipses are evaluated together (a sample has tens of them); arc length is tabulated on
    ``_ARC_SAMPLES`` chords per piece."""
    out = np.empty((len(curves), n, 3))
    lines = [i for i, c in enumerate(curves) if isinstance(c, Line)]
    if lines:  # constant speed: uniform in t is uniform in length
        p0 = np.array([curves[i].p0 for i in lines])
        p1 = np.array([curves[i].p1 for i in lines])
        out[lines] = p0[:, None] + np.linspace(0.0, 1.0, n)[None, :, None] * (p1 - p0)[:, None]
    ells = [i for i, c in enumerate(curves) if isinstance(c, Ellipse)]
    if ells:
        E = [curves[i] for i in ells]
        center, major = np.array([e.center for e in E]), np.array([e.major for e in E])
        minor = np.cross(np.array([e.normal for e in E]), major)
        ab = np.array([(e.a, e.b) for e in E])
        t0, t1 = np.array([e.t0 for e in E]), np.array([e.t1 for e in E])

        def at(t):  # (E, K) parameters -> (E, K, 3) points
            return (center[:, None] + (ab[:, 0, None] * np.cos(t))[..., None] * major[:, None]
                    + (ab[:, 1, None] * np.sin(t))[..., None] * minor[:, None])

        table = t0[:, None] + (t1 - t0)[:, None] * np.linspace(0.0, 1.0, _ARC_SAMPLES + 1)
        s = np.cumsum(np.linalg.norm(np.diff(at(table), axis=1), axis=2), axis=1)
        s = np.concatenate([np.zeros((len(E), 1)), s], axis=1)
        u = np.linspace(0.0, 1.0, n)
        out[ells] = at(np.stack([np.interp(u * si[-1], si, ti) for si, ti in zip(s, table)]))
    for i, c in enumerate(curves):
        if isinstance(c, BezierChain):
            t0, t1 = c.domain()
            t = np.linspace(t0, t1, _ARC_SAMPLES * max(1, int(np.ceil(t1 - t0))) + 1)
            out[i] = c.points(_uniform_by_length(c.points(t), t, n))
    return out


def _pixel_rows(pix: list, curve_ids: np.ndarray) -> np.ndarray:
    """(N, 4) int64 rows (v, q, y, x) of the views' curve pixels [(yx, ids)], in view order."""
    out = np.empty((sum(len(i) for _, i in pix), 4), np.int64)
    row = 0
    for v, (yx, ids) in enumerate(pix):
        rows = out[row:row + len(ids)]
        rows[:, 0] = v
        rows[:, 1] = np.searchsorted(curve_ids, ids)
        rows[:, 2:] = yx
        row += len(ids)
    return out


@dataclass
class SamplePlan:
    """Everything of a sample but its per-view images, drawn and checked (``plan_sample``):
    ``spec`` {key: (shape, dtype)} of its arrays, ``small`` the arrays already computed, and what
    ``fill_sample`` needs to write the images, depth, fg and masks. ``views`` holds the
    ``ViewData`` (or ``LazyViewData``) of the model."""

    model_id: str
    views: list
    warps: list
    small: dict
    params: list
    spec: dict
    image_dtype: str
    masks: str

    @property
    def n_views(self) -> int:
        return len(self.views)


def plan_sample(model: ModelData, *, size: tuple[int, int] | None = None, augment: Augment | None = None,
                rng: np.random.Generator | None = None, n_curve_points: int = 64,
                masks: str = "dense", image_dtype: str = "float32") -> SamplePlan:
    """The first half of ``make_sample`` (same arguments): the random draws (augmentation per
    view), the curve instances and every small array, checked; no image is decoded here."""
    if masks not in ("dense", "sparse"):
        raise ValueError(f"masks must be 'dense' or 'sparse', got {masks!r}")
    if image_dtype not in ("float32", "uint8"):
        raise ValueError(f"image_dtype must be 'float32' or 'uint8', got {image_dtype!r}")
    if not model.views:
        raise DataError(f"model {model.model_id}: no views")
    if size is None and len({(v.camera.height, v.camera.width) for v in model.views}) > 1:
        raise DataError(f"model {model.model_id}: views differ in size; pass size=(H, W)")
    warps = [ViewWarp.plan(v.camera.width, v.camera.height, size, augment, rng) for v in model.views]
    wo, ho = warps[0].out
    pix = [w.pixels(v.yx, v.ids) for v, w in zip(model.views, warps)]
    curve_ids = np.flatnonzero(np.bincount(np.concatenate([i for _, i in pix]), minlength=1))  # ids are small ints
    by_id = model.curves.by_id()
    unknown = [int(i) for i in curve_ids if int(i) not in by_id]
    if unknown:
        raise DataError(f"model {model.model_id}: curve ids {unknown[:5]} in the masks but not in curves.json")
    curves = [by_id[int(i)] for i in curve_ids]
    params = [curve_params_vector(c) for c in curves]
    small = {
        "view_ids": np.array([v.index for v in model.views], np.int64),
        "K": np.stack([w.K(v.camera.K) for v, w in zip(model.views, warps)]),
        "w2c": np.stack([v.camera.w2c for v in model.views]),
        "curve_ids": curve_ids,
        "curve_types": np.array([CURVE_CLASS_IDS[c.type] for c in curves], np.int64),
        "curve_pixels": _pixel_rows(pix, curve_ids),
        "curve_points": curve_points(curves, n_curve_points),
        "curve_param_len": np.array([len(p) for p in params], np.int64),
    }
    dtypes = {"K": np.float32, "w2c": np.float32, "curve_points": np.float32}
    n, q = len(model.views), len(curves)
    spec = {k: (a.shape, np.dtype(dtypes.get(k, a.dtype))) for k, a in small.items()}
    spec.update(images=((n, 3, ho, wo), np.dtype(image_dtype)), depth=((n, 1, ho, wo), np.dtype(np.float32)),
                fg=((n, 1, ho, wo), np.dtype(np.float32)),
                curve_params=((q, max([MIN_PARAM_DIM, *map(len, params)])), np.dtype(np.float32)))
    if masks == "dense":
        spec["curve_masks"] = ((n, q, ho, wo), np.dtype(np.bool_))
    return SamplePlan(model.model_id, list(model.views), warps, small, params, spec, image_dtype, masks)


ZEROED = ("curve_params", "curve_masks")  # the arrays ``fill_sample`` writes only in part


def fill_sample(plan: SamplePlan, out: dict) -> None:
    """Write the sample of ``plan`` into ``out`` {key: array of ``plan.spec``'s shape}, whose
    ``ZEROED`` arrays are all zeros; the per-view images are decoded here, one view at a time,
    straight into their place."""
    for k, a in plan.small.items():
        out[k][...] = a
    for j, p in enumerate(plan.params):
        out["curve_params"][j, :len(p)] = p
    for k, (v, w) in enumerate(zip(plan.views, plan.warps)):
        # channel planes first: a contiguous plane converts ~2x faster than a strided HWC channel
        for c, plane in enumerate(cv2.split(w.rgb(v.rgb))):
            if plan.image_dtype == "uint8":
                out["images"][k, c] = plane
            else:
                np.multiply(plane, np.float32(1 / 255), out=out["images"][k, c])
        out["depth"][k, 0] = w.depth(v.depth)
        out["fg"][k, 0] = w.mask(v.fg)
    if plan.masks == "dense":
        out["curve_masks"][tuple(plan.small["curve_pixels"].T)] = True


def make_sample(model: ModelData, *, size: tuple[int, int] | None = None, augment: Augment | None = None,
                rng: np.random.Generator | None = None, n_curve_points: int = 64,
                masks: str = "dense", image_dtype: str = "float32") -> dict:
    """The sample of ``model`` over all its decoded views as numpy arrays (see the module
    docstring): ``plan_sample`` then ``fill_sample`` into fresh arrays.

    ``size``: output (H, W) (default the views' own, which must then agree); ``augment`` with
    ``rng``: random scale / crop / blur per view; ``masks``: "dense" adds ``curve_masks``,
    "sparse" keeps only ``curve_pixels``. ``image_dtype``: "float32" (in [0, 1]) or "uint8"
    (0-255, a quarter of the bytes: divide on the GPU).
    """
    plan = plan_sample(model, size=size, augment=augment, rng=rng, n_curve_points=n_curve_points,
                       masks=masks, image_dtype=image_dtype)
    out = {k: (np.zeros if k in ZEROED else np.empty)(shape, dt) for k, (shape, dt) in plan.spec.items()}
    fill_sample(plan, out)
    out["model_id"] = model.model_id
    return out
