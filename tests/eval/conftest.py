"""A small, asymmetric ground-truth part: a box's 12 edges, a circle on its top, a Bezier on a side."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from wireframe100k.curves import BezierChain, CurvesDocument, Ellipse, Line


def box_part_curves(size=(1.0, 0.6, 0.4)) -> list:
    sx, sy, sz = size
    corners = {c: np.array([c[0] * sx - sx / 2, c[1] * sy - sy / 2, c[2] * sz])
               for c in itertools.product((0, 1), repeat=3)}
    curves = []
    for a, b in itertools.combinations(sorted(corners), 2):
        if sum(x != y for x, y in zip(a, b)) == 1:  # box edges join corners differing in one axis
            curves.append(Line(id=len(curves), p0=corners[a], p1=corners[b]))
    curves.append(Ellipse(id=20, center=[0.2, 0.05, sz], normal=[0, 0, 1], major=[1, 0, 0], a=0.15, b=0.15))
    curves.append(BezierChain(id=30, segments=[[[-0.4, -sy / 2, 0.05], [-0.2, -sy / 2, 0.35],
                                                [0.1, -sy / 2, -0.1], [0.4, -sy / 2, 0.3]]]))
    # A seam line (not sharp) that the default selection leaves out.
    curves.append(Line(id=40, p0=[0, 0.1, 0.0], p1=[0, 0.1, sz], sharp=False, seam=True))
    return curves


@pytest.fixture
def part_doc() -> CurvesDocument:
    return CurvesDocument(model_id="part", curves=box_part_curves())
