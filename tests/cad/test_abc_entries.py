"""ABC features entries the sample does not have: rational and periodic B-splines, ellipses,
curves of no analytic type (numpy only)."""

from __future__ import annotations

import numpy as np
import pytest

from wireframe100k.cad.abc import features_curves
from wireframe100k.curves import BezierChain, Ellipse

from .conftest import polyline_distance

S = np.sqrt(0.5)


def test_rational_quarter_circles_within_tolerance():
    """A full circle of radius 2 as a rational quadratic B-spline (4 quarter arcs)."""
    poles = [[2, 0, 0], [2, 2, 0], [0, 2, 0], [-2, 2, 0], [-2, 0, 0], [-2, -2, 0], [0, -2, 0], [2, -2, 0], [2, 0, 0]]
    w = [1, S, 1, S, 1, S, 1, S, 1]
    knots = [0, 0, 0, 1, 1, 2, 2, 3, 3, 4, 4, 4]
    entry = {"type": "BSpline", "sharp": True, "degree": 2, "knots": knots, "poles": poles,
             "weights": w, "rational": True, "closed": True, "vert_parameters": [0.0, 4.0]}
    (c,) = features_curves([entry], 1e-6)
    assert isinstance(c, BezierChain) and c.sharp and not c.seam
    p = c.points(np.linspace(*c.domain(), 4001))
    assert np.abs(np.linalg.norm(p[:, :2], axis=1) - 2).max() <= 1e-6
    assert np.abs(p[:, 2]).max() == 0
    assert c.length() == pytest.approx(4 * np.pi, rel=1e-6)


def test_periodic_bspline_poles_wrap():
    """Closed cubic with 6 poles and uniform unclamped knots: 3 poles wrap around."""
    ang = np.linspace(0, 2 * np.pi, 6, endpoint=False)
    poles = np.stack([np.cos(ang), np.sin(ang), 0 * ang], axis=1).tolist()
    knots = list(range(-3, 10))  # 13 knots of a cubic need 9 poles: the 6 + 3 wrapped
    entry = {"type": "BSpline", "sharp": False, "degree": 3, "knots": knots, "poles": poles,
             "rational": False, "closed": True, "vert_parameters": [0.0, 6.0]}
    (c,) = features_curves([entry], 1e-9)
    e = c.endpoints()
    assert np.linalg.norm(e[0] - e[1]) < 1e-12  # closed
    r = np.linalg.norm(c.points(np.linspace(*c.domain(), 1001))[:, :2], axis=1)
    assert 0.8 < r.min() and r.max() < 1.0


def test_ellipse_entry_axis_and_radii():
    """ABC names the radii unreliably: a is the larger, along x_axis; centre from the foci."""
    a, b = 5.0, 3.0
    f = np.sqrt(a * a - b * b)
    x, y = np.array([0.0, 1, 0]), np.array([0.0, 0, 1])
    entry = {"type": "Ellipse", "sharp": True, "focus1": (f * x).tolist(), "focus2": (-f * x).tolist(),
             "x_axis": x.tolist(), "y_axis": y.tolist(), "z_axis": [1, 0, 0], "x_radius": b, "y_radius": a,
             "vert_parameters": [0.5, 2.0]}
    (c,) = features_curves([entry], 1e-6)
    assert isinstance(c, Ellipse) and (c.a, c.b) == (a, b) and (c.t0, c.t1) == (0.5, 2.0)
    assert np.allclose(c.center, 0) and np.allclose(c.major, x) and np.allclose(c.minor, y)
    p = c.points(np.linspace(0.5, 2.0, 50))
    assert np.allclose((p @ x / a) ** 2 + (p @ y / b) ** 2, 1)


def test_full_circle_listed_from_one_vertex():
    entry = {"type": "Circle", "sharp": True, "location": [1, 2, 3], "radius": 2.0, "x_axis": [1, 0, 0],
             "y_axis": [0, 1, 0], "z_axis": [0, 0, 1], "vert_parameters": [1.0, 1.0]}
    (c,) = features_curves([entry], 1e-6)
    assert c.t1 - c.t0 == pytest.approx(2 * np.pi)


def test_other_curve_through_its_obj_vertices_and_zero_length_lines():
    verts = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [2, 1, 0.5]], dtype=float)
    entries = [{"type": "Other", "sharp": True, "vert_indices": [0, 1, 2, 3], "vert_parameters": [0, 1, 2, 3]},
               {"type": "Line", "sharp": True, "location": [0, 0, 0], "direction": [1, 0, 0],
                "vert_parameters": [2.0, 2.0]}]
    curves = features_curves(entries, 1e-6, mesh_vertices=verts)
    assert [c.id for c in curves] == [0]  # the zero-length line is left out
    pts = curves[0].points(np.linspace(*curves[0].domain(), 301))
    assert polyline_distance(pts, verts).max() < 1e-12
    from wireframe100k.errors import CadError

    with pytest.raises(CadError, match="curve 0 \\(Other\\): has no analytic form"):
        features_curves(entries[:1], 1e-6)
