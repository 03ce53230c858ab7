"""Exact endpoint merging after refinement (numpy / scipy).

Endpoints of different curves closer than a radius form groups (connected components of the
"closer than" graph). Line endpoints and Bezier end control points in a group move to one point:
the mean of the group's arc endpoints when it has any (an arc's end cannot move without changing
its circle), else the mean of the group. A group holding both ends of one curve is left alone,
since merging would collapse that curve.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from ..curves import BezierChain, Curve, Ellipse, Line


def _ends(c: Curve):
    """Endpoints of an open curve, or None for a closed one."""
    if isinstance(c, Ellipse) and c.t1 - c.t0 >= 2 * np.pi - 1e-9:
        return None
    return c.endpoints()


def _moved(c: Curve, end: int, p: np.ndarray) -> Curve:
    if isinstance(c, Line):
        return replace(c, p0=p) if end == 0 else replace(c, p1=p)
    if isinstance(c, BezierChain):
        seg = c.segments.copy()
        if end == 0:
            seg[0, 0] = p
        else:
            seg[-1, 3] = p
        return replace(c, segments=seg)
    return c


def snap_endpoints(curves: list[Curve], radius: float) -> list[Curve]:
    """The curves with endpoints of different curves within ``radius`` (m) merged (module docstring)."""
    owner, which, pts = [], [], []
    for i, c in enumerate(curves):
        e = _ends(c)
        if e is not None:
            for k in (0, 1):
                owner.append(i)
                which.append(k)
                pts.append(e[k])
    if len(pts) < 2:
        return list(curves)
    owner_a, pts = np.array(owner), np.array(pts)
    pairs = cKDTree(pts).query_pairs(radius, output_type="ndarray")
    pairs = pairs[owner_a[pairs[:, 0]] != owner_a[pairs[:, 1]]]
    n = len(pts)
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, label = connected_components(graph, directed=False)
    out = list(curves)
    for g in np.unique(label):
        members = np.nonzero(label == g)[0]
        if len(members) < 2 or len(set(owner_a[members])) < len(members):
            continue
        fixed = [m for m in members if isinstance(curves[owner[m]], Ellipse)]
        target = pts[fixed].mean(axis=0) if fixed else pts[members].mean(axis=0)
        for m in members:
            out[owner[m]] = _moved(out[owner[m]], which[m], target)
    return out
