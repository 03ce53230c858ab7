"""Cubic Bezier conversion of smooth curves (numpy only)."""

from __future__ import annotations

import numpy as np
import pytest

from wireframe100k.cad.bezier import MAX_SEGMENTS, BezierFitError, bernstein3, bezier_chain
from wireframe100k.curves import BezierChain


def _chain_points(ctrl, u_breaks, u):
    """Evaluate the chain at source parameters u (piece k maps [u_k, u_k+1] linearly to [0, 1])."""
    k = np.clip(np.searchsorted(u_breaks, u, side="right") - 1, 0, len(ctrl) - 1)
    s = (u - u_breaks[k]) / (u_breaks[k + 1] - u_breaks[k])
    return np.einsum("nj,njd->nd", bernstein3(s), ctrl[k])


def test_cubic_polynomial_is_exact():
    c = np.array([[1.0, -2.0, 0.5], [0.3, 1.0, -1.0], [2.0, 0.0, 0.1], [-1.0, 0.5, 0.0]])

    def f(u):
        U = np.stack([np.ones_like(u), u, u**2, u**3], axis=1)
        dU = np.stack([np.zeros_like(u), np.ones_like(u), 2 * u, 3 * u**2], axis=1)
        return U @ c, dU @ c

    ctrl, ub = bezier_chain(f, [-1.0, 2.0], 1e-9)
    assert ctrl.shape == (1, 4, 3)
    u = np.linspace(-1, 2, 101)
    assert np.abs(_chain_points(ctrl, ub, u) - f(u)[0]).max() < 1e-8


@pytest.mark.parametrize("tol", [1e-3, 1e-5, 1e-7])
def test_helix_within_tolerance(tol):
    def f(u):
        return (np.stack([np.cos(u), np.sin(u), 0.2 * u], axis=1),
                np.stack([-np.sin(u), np.cos(u), 0.2 * np.ones_like(u)], axis=1))

    ctrl, ub = bezier_chain(f, [0.0, 3 * np.pi], tol)
    u = np.linspace(0, 3 * np.pi, 20001)
    err = np.linalg.norm(_chain_points(ctrl, ub, u) - f(u)[0], axis=1).max()
    assert err <= tol
    # h^4 convergence: 100x tighter tolerance costs about 100^(1/4) ~ 3.2x the pieces, not 100x.
    assert len(ctrl) <= 3 * np.pi / (tol ** 0.25) * 1.0
    chain = BezierChain(id=0, segments=ctrl)
    assert chain.endpoints() == pytest.approx(f(np.array([0.0, 3 * np.pi]))[0])


def test_kink_at_a_break_keeps_both_one_sided_tangents():
    """A polyline through (0,0,0), (1,0,0), (1,1,0) as a function with a kink at u = 1."""
    def f(u):
        p = np.where(u[:, None] <= 1, np.stack([u, 0 * u, 0 * u], 1), np.stack([1 + 0 * u, u - 1, 0 * u], 1))
        d = np.where(u[:, None] < 1, [[1.0, 0, 0]], [[0, 1.0, 0]])
        return p, d

    ctrl, ub = bezier_chain(f, [0.0, 1.0, 2.0], 1e-9)
    assert len(ctrl) == 2
    u = np.linspace(0, 2, 201)
    assert np.abs(_chain_points(ctrl, ub, u) - f(u)[0]).max() < 1e-8


def test_undeclared_kink_converges_and_a_jump_is_refused():
    def kink(u):  # a kink at u = 1/3 that the caller did not declare: error falls as h, slowly
        return (np.stack([u, np.abs(u - 1 / 3), 0 * u], 1),
                np.stack([np.ones_like(u), np.sign(u - 1 / 3), 0 * u], 1))

    ctrl, ub = bezier_chain(kink, [0.0, 1.0], 1e-4)
    u = np.linspace(0, 1, 30001)
    assert np.linalg.norm(_chain_points(ctrl, ub, u) - kink(u)[0], axis=1).max() <= 1e-4
    with pytest.raises(BezierFitError, match="not smooth near parameter 0.333"):
        bezier_chain(kink, [0.0, 1.0], 1e-13)

    def jump(u):
        return np.stack([u, (u > 0.5).astype(float), 0 * u], 1), np.stack([np.ones_like(u), 0 * u, 0 * u], 1)

    with pytest.raises(BezierFitError, match="not smooth near parameter 0.5"):
        bezier_chain(jump, [0.0, 1.0], 1e-3)


def test_too_many_segments_is_refused():
    def wiggle(u):  # 2000 full waves: more pieces than MAX_SEGMENTS at this tolerance
        w = 2 * np.pi * 2000
        return (np.stack([u, 0.1 * np.sin(w * u), 0 * u], 1),
                np.stack([np.ones_like(u), 0.1 * w * np.cos(w * u), 0 * u], 1))

    with pytest.raises(BezierFitError, match=f"after {MAX_SEGMENTS} segments"):
        bezier_chain(wiggle, [0.0, 1.0], 1e-9)


def test_degenerate_range_is_refused():
    with pytest.raises(BezierFitError):
        bezier_chain(lambda u: (np.zeros((len(u), 3)), np.zeros((len(u), 3))), [1.0, 1.0], 1e-3)
