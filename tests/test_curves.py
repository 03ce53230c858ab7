"""Curve primitives and the curves.json schema."""

import json
import math

import numpy as np
import pytest

from wireframe100k.curves import (
    BezierChain,
    CurveSchemaError,
    CurvesDocument,
    Ellipse,
    Line,
    curve_from_dict,
    curve_to_dict,
    sample_curves,
)


def _rot(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def test_line_geometry():
    ln = Line(id=3, p0=[0, 0, 0], p1=[3, 4, 0])
    assert ln.length() == pytest.approx(5.0)
    p = ln.sample(1.0)
    assert len(p) == 6
    assert np.allclose(np.linalg.norm(np.diff(p, axis=0), axis=1), 1.0)
    assert np.allclose(ln.tangents([0.3]), [[3, 4, 0]])
    assert np.allclose(ln.bbox(), [[0, 0, 0], [3, 4, 0]])


def test_circle_and_arc_lengths_and_sampling():
    c = Ellipse(id=0, center=[1, 2, 3], normal=[0, 0, 1], major=[1, 0, 0], a=2, b=2)
    assert c.length() == pytest.approx(4 * math.pi)
    assert c.closed
    pts = c.sample(0.01)
    assert np.allclose(np.linalg.norm(pts - [1, 2, 3], axis=1), 2.0)
    steps = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    assert steps.max() <= 0.01 + 1e-9 and steps.min() > 0.0099
    arc = Ellipse(id=1, center=[0, 0, 0], normal=[0, 0, 1], major=[1, 0, 0], a=1, b=1, t0=0, t1=math.pi / 2)
    assert not arc.closed
    assert np.allclose(arc.endpoints(), [[1, 0, 0], [0, 1, 0]])
    assert np.allclose(arc.bbox(), [[0, 0, 0], [1, 1, 0]], atol=1e-6)


def test_ellipse_length_matches_ramanujan():
    e = Ellipse(id=0, center=[0, 0, 0], normal=[0, 1, 0], major=[0, 0, 1], a=3, b=1)
    h = ((3 - 1) / (3 + 1)) ** 2
    ramanujan = math.pi * 4 * (1 + 3 * h / (10 + math.sqrt(4 - 3 * h)))
    assert e.length() == pytest.approx(ramanujan, rel=1e-5)
    # minor axis is normal x major = y x z = x
    assert np.allclose(e.points([math.pi / 2]), [[1, 0, 0]])


def test_bezier_chain_is_continuous_and_matches_line():
    seg = np.array([[[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0]],
                    [[3, 0, 0], [3, 1, 0], [3, 2, 0], [3, 3, 0]]], float)
    bz = BezierChain(id=7, segments=seg)
    assert bz.domain() == (0.0, 2.0)
    assert bz.length() == pytest.approx(6.0, rel=1e-6)
    assert np.allclose(bz.points([0, 1, 2]), [[0, 0, 0], [3, 0, 0], [3, 3, 0]])
    assert np.allclose(bz.tangents([0.5]), [[3, 0, 0]])


def test_similarity_transform_all_types():
    R, s, t = _rot([1, 2, 3], 0.7), 2.5, np.array([0.1, -0.2, 0.3])
    curves = [Line(id=0, p0=[0, 0, 0], p1=[1, 1, 0]),
              Ellipse(id=1, center=[0, 1, 0], normal=[0, 0, 1], major=[1, 0, 0], a=2, b=1, t0=0.2, t1=2.0),
              BezierChain(id=2, segments=np.random.default_rng(0).normal(size=(2, 4, 3)))]
    for c in curves:
        u = np.linspace(*c.domain(), 17)
        moved = c.transformed(s, R, t)
        assert np.allclose(moved.points(u), s * c.points(u) @ R.T + t)
        assert moved.length() == pytest.approx(s * c.length(), rel=1e-6)


def test_roundtrip_document(tmp_path):
    doc = CurvesDocument(model_id="m", curves=[
        Line(id=10, p0=[0, 0, 0], p1=[1, 0, 0], sharp=False),
        Ellipse(id=0, center=[0, 0, 1], normal=[0, 0, 1], major=[1, 0, 0], a=0.5, b=0.25, seam=True),
        BezierChain(id=3, segments=np.arange(12, dtype=float).reshape(1, 4, 3))])
    path = tmp_path / "curves.json"
    doc.save(path)
    back = CurvesDocument.load(path)
    assert [c.id for c in back.curves] == [10, 0, 3]
    assert back.dumps() == doc.dumps()
    assert json.loads(path.read_text())["schema"] == "wireframe100k.curves/1"
    pts, ids = sample_curves(back.curves, 0.1)
    assert set(ids.tolist()) == {0, 3, 10} and pts.shape[1] == 3


@pytest.mark.parametrize("bad, msg", [
    ({"id": 1, "type": "line", "p0": [0, 0], "p1": [1, 0, 0]}, "curve #0 (id 1): field 'p0' must be a list of 3"),
    ({"id": 1, "type": "line", "p0": [0, 0, 0], "p1": [0, 0, 0]}, "zero length"),
    ({"id": 2, "type": "ellipse", "center": [0, 0, 0], "normal": [0, 0, 2], "major": [1, 0, 0],
      "a": 1, "b": 1, "t0": 0, "t1": 1}, "field 'normal' must be a unit vector"),
    ({"id": 2, "type": "ellipse", "center": [0, 0, 0], "normal": [0, 0, 1], "major": [1, 0, 0],
      "a": 1, "b": 2, "t0": 0, "t1": 1}, "a >= b > 0"),
    ({"id": 2, "type": "ellipse", "center": [0, 0, 0], "normal": [0, 0, 1], "major": [1, 0, 0],
      "a": 1, "b": 1, "t0": 0}, "missing field 't1'"),
    ({"id": 3, "type": "bezier", "segments": [[[0, 0, 0]]]}, "shape (S, 4, 3)"),
    ({"id": 4, "type": "spline"}, "field 'type' must be one of"),
    ({"id": -1, "type": "line"}, "field 'id' must be a non-negative integer"),
    ({"id": 5, "type": "line", "p0": [0, 0, 0], "p1": [1, 0, float("nan")]}, "must be finite"),
])
def test_schema_rejects_malformed(bad, msg):
    with pytest.raises(CurveSchemaError, match=msg.replace("(", r"\(").replace(")", r"\)")):
        curve_from_dict(bad)


def test_document_rejects_duplicate_ids_and_names_file(tmp_path):
    line = curve_to_dict(Line(id=1, p0=[0, 0, 0], p1=[1, 0, 0]))
    p = tmp_path / "c.json"
    p.write_text(json.dumps({"schema": "wireframe100k.curves/1", "model_id": "x", "curves": [line, line]}))
    with pytest.raises(CurveSchemaError, match=r"c\.json: curve #1 \(id 1\): duplicate id"):
        CurvesDocument.load(p)
    p.write_text("{not json")
    with pytest.raises(CurveSchemaError, match="not valid JSON"):
        CurvesDocument.load(p)
