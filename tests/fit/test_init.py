"""Initial fits from noisy points with outliers: the right type, the right parameters."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wireframe100k.curves import BezierChain, Ellipse, Line
from wireframe100k.eval.metrics import nearest_distances
from wireframe100k.fit import FitSettings
from wireframe100k.fit.init import _arc_range, candidates, order_points

UNIT = 3e-3  # a pixel footprint of 3 mm, as at 512 px and ~2 m


def noisy_points(curve, rng, noise=0.6 * UNIT, outliers=0.05, spacing=UNIT):
    """Points along ``curve`` with isotropic Gaussian noise and uniform outliers in its box."""
    p = curve.sample(spacing)
    p = p + rng.normal(0, noise, p.shape)
    n_out = int(outliers * len(p))
    lo, hi = curve.bbox()
    pad = 0.05
    out = rng.uniform(lo - pad, hi + pad, (n_out, 3))
    return rng.permutation(np.concatenate([p, out]))


def max_error(fitted, truth) -> float:
    a, b = fitted.sample(1e-3), truth.sample(1e-3)
    return max(nearest_distances(a, b).max(), nearest_distances(b, a).max())


TRUTHS = {
    "line": Line(id=0, p0=[0.1, -0.2, 0.3], p1=[0.6, 0.25, 0.1]),
    "circle": Ellipse(id=0, center=[0.2, 0.1, 0.3], normal=np.array([1.0, 1.0, 1.0]) / math.sqrt(3),
                      major=np.array([1.0, -1.0, 0.0]) / math.sqrt(2), a=0.12, b=0.12),
    "arc": Ellipse(id=0, center=[0.0, 0.0, 0.2], normal=[0, 0, 1.0], major=[1.0, 0, 0], a=0.25, b=0.25,
                   t0=0.5, t1=2.6),
    "ellipse": Ellipse(id=0, center=[0.0, 0.3, 0.2], normal=[0, 1.0, 0], major=[1.0, 0, 0], a=0.3, b=0.15),
    "bezier": BezierChain(id=0, segments=[[[0, 0, 0], [0.2, 0.3, 0.1], [0.4, -0.2, 0.3], [0.6, 0.1, 0.0]]]),
}
KIND = {"line": "line", "circle": "circle", "arc": "circle", "ellipse": "ellipse", "bezier": "bezier"}


@pytest.mark.parametrize("name", sorted(TRUTHS))
def test_type_and_shape_from_noisy_points(name, rng):
    truth = TRUTHS[name]
    best = candidates(noisy_points(truth, rng), UNIT, FitSettings(), rng)[0]
    assert best.kind == KIND[name]
    assert max_error(best.curve, truth) < 4 * UNIT
    if name == "arc":
        assert not best.curve.closed and abs((best.curve.t1 - best.curve.t0) - 2.1) < 0.05
    if name == "circle":
        assert best.curve.closed and abs(best.curve.a - 0.12) < UNIT / 2


def test_predicted_class_restricts_the_candidates(rng):
    pts = noisy_points(TRUTHS["arc"], rng)
    assert {c.kind for c in candidates(pts, UNIT, FitSettings(), rng, cls="bezier")} == {"bezier"}
    assert {c.kind for c in candidates(pts, UNIT, FitSettings(), rng, cls="line")} == {"line"}


def test_a_straight_edge_is_a_line_not_a_flat_curve(rng):
    """The two faces of an edge lift to an L-shaped band; nothing curved may explain it better."""
    t = rng.uniform(0, 1, 3000)
    side = rng.integers(0, 2, 3000)
    off = rng.uniform(0, 1.5 * UNIT, 3000)
    p = np.stack([t, np.where(side == 0, off, 0.0), np.where(side == 1, -off, 0.0)], axis=1)
    cands = candidates(p, UNIT, FitSettings(), rng)
    assert cands[0].kind == "line"


def test_points_are_ordered_along_a_u_shape():
    s = np.linspace(0, 1, 400)
    # A U whose ends are closer to each other than to its bottom: PCA ordering would fail.
    u = np.stack([np.cos(np.pi * s), 0.05 * np.sin(np.pi * s) + np.sin(np.pi * s), 0 * s], axis=1)
    perm = np.random.default_rng(0).permutation(len(s))
    t = order_points(u[perm])
    t = t if t[np.argmin(perm)] < 0.5 else 1 - t
    assert np.corrcoef(t, s[perm])[0, 1] > 0.999


def test_arc_range_wraps_and_closes():
    assert _arc_range(np.linspace(0, 2 * np.pi, 100, endpoint=False), math.radians(30)) == (0.0, 2 * np.pi)
    t0, t1 = _arc_range(np.array([5.9, 6.1, 0.1, 0.3]), math.radians(30))
    assert t0 == pytest.approx(5.9) and t1 == pytest.approx(0.3 + 2 * np.pi)
