"""ABC dataset features YAML (``*_features_NNN.yml``) -> curve primitives (numpy / scipy, no OCP).

ABC lists one entry per B-rep edge, in the canonical ``TopExp.MapShapes`` order, so entry i is
curve id i. Each entry has ``type`` (Line, Circle, Ellipse, BSpline, Other...), ``sharp``, the
geometry of the edge's underlying curve, and ``vert_indices`` / ``vert_parameters``: the ABC mesh
vertices on the edge and their curve parameters. The edge's parameter range is the first and last
of ``vert_parameters`` (ABC writes the interior ones scaled on some curves, the ends are exact).

Geometry, CAD frame, point(t):

- Line: ``location + t direction``;
- Circle: ``location + r cos t x_axis + r sin t y_axis``;
- Ellipse: centre (``location``, or the foci's midpoint) ``+ a cos t x_axis + b sin t y_axis``
  with ``x_axis`` the major axis (a is the larger of ``x_radius`` / ``y_radius``: ABC's own
  naming of the two is not reliable);
- BSpline: ``degree``, flat ``knots``, ``poles``, ``rational`` + ``weights``, ``closed`` (a
  periodic curve lists fewer poles than its knots need; they wrap around).
"""

from __future__ import annotations

import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import yaml
from scipy.interpolate import BSpline

from ..curves import BezierChain, Curve, Ellipse, Line
from ..errors import CadError
from .bezier import BezierFitError, bezier_chain

_TOP_KEY = re.compile(r"^[A-Za-z_]\w*:", re.M)


def read_features(path) -> list[dict]:
    """The raw ``curves`` entries of a features YAML (``CadError`` if missing, empty or invalid).

    Only the top-level ``curves`` block is parsed: the ``surfaces`` block is most of the file and
    is not needed (ABC's files put every top-level key at column 0, list items start with "- ").
    """
    path = Path(path)
    if not path.is_file():
        raise CadError("features file not found", path=path)
    text = path.read_text(errors="replace")
    if not text.strip():
        raise CadError("features file is empty", path=path)
    start = re.search(r"^curves:", text, re.M)
    if start is None:
        raise CadError("features file has no top-level 'curves' list", path=path)
    end = _TOP_KEY.search(text, start.end())
    try:
        data = yaml.load(text[start.start():end.start() if end else len(text)], Loader=yaml.CSafeLoader)
    except yaml.YAMLError as e:
        raise CadError(f"features file is not valid YAML ({_one_line(e)})", path=path) from None
    curves = data.get("curves") if isinstance(data, dict) else None
    if curves is None:
        curves = []
    if not isinstance(curves, list) or not all(isinstance(c, dict) for c in curves):
        raise CadError("features 'curves' must be a list of mappings", path=path)
    return curves


def _one_line(e: Exception) -> str:
    return " ".join(str(e).split())


def abc_sharp(curves: list[dict], path=None) -> list[bool]:
    """ABC's ``sharp`` flag of each entry."""
    out = []
    for i, c in enumerate(curves):
        s = c.get("sharp")
        if not isinstance(s, bool):
            raise CadError(f"curve {i}: 'sharp' must be true or false, got {s!r}", path=path)
        out.append(s)
    return out


class _Entry:
    """Typed access to one ABC curve entry; every bad field is a ``CadError`` naming it."""

    def __init__(self, d: dict, index: int, path):
        self.d, self.index, self.path = d, index, path

    def fail(self, msg: str):
        raise CadError(f"curve {self.index} ({self.d.get('type')}): {msg}", path=self.path)

    def array(self, key: str, shape: tuple) -> np.ndarray:
        if key not in self.d:
            self.fail(f"missing field '{key}'")
        try:
            a = np.asarray(self.d[key], dtype=np.float64)
        except (TypeError, ValueError):
            self.fail(f"field '{key}' must be numbers")
        if a.ndim != len(shape) or any(s is not None and s != n for s, n in zip(shape, a.shape)):
            self.fail(f"field '{key}' has shape {a.shape}, expected {tuple('N' if s is None else s for s in shape)}")
        if not np.all(np.isfinite(a)):
            self.fail(f"field '{key}' must be finite")
        return a

    def number(self, key: str) -> float:
        return float(self.array(key, ()))

    def unit(self, key: str) -> np.ndarray:
        v = self.array(key, (3,))
        n = np.linalg.norm(v)
        if n < 1e-12:
            self.fail(f"field '{key}' is a zero vector")
        return v / n

    def param_range(self) -> tuple[float, float]:
        """The edge's end parameters as listed (equal for a closed edge listed from one vertex)."""
        vp = self.array("vert_parameters", (None,))
        if vp.size < 2:
            self.fail("needs at least two 'vert_parameters' (the edge's ends)")
        return float(vp[0]), float(vp[-1])


def _line(e: _Entry) -> Line | None:
    """The segment, or None for a zero-length one (a sliver edge: no curve to draw)."""
    loc, direction = e.array("location", (3,)), e.array("direction", (3,))
    t0, t1 = e.param_range()
    p0, p1 = loc + t0 * direction, loc + t1 * direction
    return Line(id=e.index, p0=p0, p1=p1) if np.any(p0 != p1) else None


def _conic(e: _Entry) -> Ellipse:
    x = e.unit("x_axis")
    y = e.unit("y_axis")
    if abs(x @ y) > 1e-6:
        e.fail("'x_axis' and 'y_axis' are not orthogonal")
    if e.d["type"] == "Circle":
        a = b = e.number("radius")
        centre = e.array("location", (3,))
    else:
        r1, r2 = e.number("x_radius"), e.number("y_radius")
        a, b = max(r1, r2), min(r1, r2)
        centre = (e.array("location", (3,)) if "location" in e.d
                  else 0.5 * (e.array("focus1", (3,)) + e.array("focus2", (3,))))
    if not b > 0:
        e.fail(f"radius must be positive, got {b}")
    t0, t1 = e.param_range()
    if t0 == t1:  # a full circle listed from one vertex back to it
        t1 = t0 + 2 * np.pi
    if t1 < t0:  # listed against the curve's direction: same point set, increasing parameter
        t0, t1 = t1, t0
    if not (t0 < t1 <= t0 + 2 * np.pi + 1e-9):
        e.fail(f"parameter range [{t0}, {t1}] is not an arc of at most 2 pi")
    # normal = x cross y, so that normal x major = y_axis whatever the handedness ABC wrote.
    normal = np.cross(x, y)
    return Ellipse(id=e.index, center=centre, normal=normal / np.linalg.norm(normal), major=x,
                   a=a, b=b, t0=t0, t1=min(t1, t0 + 2 * np.pi))


def _bspline_evaluator(e: _Entry):
    """(evaluate(u) -> points, derivatives; knots) of an ABC B-spline entry."""
    k = e.d.get("degree")
    if not isinstance(k, int) or isinstance(k, bool) or k < 1:
        e.fail(f"'degree' must be a positive integer, got {k!r}")
    knots = e.array("knots", (None,))
    poles = e.array("poles", (None, 3))
    if np.any(np.diff(knots) < 0):
        e.fail("'knots' must be non-decreasing")
    need = knots.size - k - 1
    if need != len(poles):
        if need > len(poles) and e.d.get("closed") and len(poles) >= k:
            poles = np.concatenate([poles, poles[: need - len(poles)]])  # periodic: poles wrap
        else:
            e.fail(f"{len(poles)} poles do not fit {knots.size} knots of degree {k}")
    rational = bool(e.d.get("rational", False))
    if rational:
        w = e.array("weights", (None,))
        if w.size < len(poles):
            w = np.concatenate([w, w[: len(poles) - w.size]]) if e.d.get("closed") else w
        if w.size != len(poles) or np.any(w <= 0):
            e.fail("'weights' must be one positive number per pole")
        spline = BSpline(knots, np.concatenate([poles * w[:, None], w[:, None]], axis=1), k)
    else:
        spline = BSpline(knots, poles, k)
    deriv = spline.derivative()

    def evaluate(u: np.ndarray):
        p, d = spline(u), deriv(u)
        if not rational:
            return p, d
        wt, dw = p[:, 3:], d[:, 3:]
        c = p[:, :3] / wt
        return c, (d[:, :3] - c * dw) / wt

    return evaluate, knots, k


def _bspline(e: _Entry, tolerance: float) -> BezierChain:
    evaluate, knots, k = _bspline_evaluator(e)
    lo, hi = knots[k], knots[-k - 1]
    t0, t1 = e.param_range() if "vert_parameters" in e.d else (lo, hi)
    t0, t1 = (lo, hi) if t0 == t1 else (min(t0, t1), max(t0, t1))
    if not (lo - 1e-9 * (hi - lo) <= t0 < t1 <= hi + 1e-9 * (hi - lo)):
        e.fail(f"parameter range [{t0}, {t1}] is outside the knots' domain [{lo}, {hi}]")
    t0, t1 = max(t0, lo), min(t1, hi)
    inner = knots[(knots > t0) & (knots < t1)]
    try:
        segments, _ = bezier_chain(evaluate, np.concatenate([[t0], inner, [t1]]), tolerance)
    except BezierFitError as err:
        e.fail(str(err))
    return BezierChain(id=e.index, segments=segments)


def _polyline(e: _Entry, mesh_vertices) -> BezierChain:
    """An ABC curve of no analytic type, through its mesh vertices (straight cubic pieces)."""
    if mesh_vertices is None:
        e.fail("has no analytic form; its mesh vertices (an OBJ beside the features) are needed")
    idx = e.array("vert_indices", (None,)).astype(np.int64)
    if idx.size < 2 or idx.min() < 0 or idx.max() >= len(mesh_vertices):
        e.fail("'vert_indices' do not index the mesh's vertices")
    p = np.asarray(mesh_vertices, dtype=np.float64)[idx]
    p = p[np.concatenate([[True], np.linalg.norm(np.diff(p, axis=0), axis=1) > 0])]
    if len(p) < 2:
        e.fail("its mesh vertices are all the same point")
    a, b = p[:-1], p[1:]
    return BezierChain(id=e.index, segments=np.stack([a, (2 * a + b) / 3, (a + 2 * b) / 3, b], axis=1))


def features_curves(curves: list[dict], tolerance: float, path=None, mesh_vertices=None) -> list[Curve]:
    """Curve primitives (CAD frame) with ABC's ``sharp`` flag; ``seam`` is unknown here (False).
    Zero-length lines are left out (ids need not be contiguous).

    ``tolerance`` (CAD units) bounds the Bezier conversion of B-splines. ``mesh_vertices`` (V, 3)
    are the ABC OBJ's vertices, used only for curves of no analytic type.
    """
    sharp = abc_sharp(curves, path)
    out: list[Curve] = []
    for i, d in enumerate(curves):
        e = _Entry(d, i, path)
        kind = d.get("type")
        if kind == "Line":
            c = _line(e)
        elif kind in ("Circle", "Ellipse"):
            c = _conic(e)
        elif kind == "BSpline":
            c = _bspline(e, tolerance)
        elif isinstance(kind, str):
            c = _polyline(e, mesh_vertices)
        else:
            e.fail(f"'type' must be a curve type name, got {kind!r}")
        if c is not None:
            out.append(replace(c, sharp=sharp[i], seam=False))
    return out
