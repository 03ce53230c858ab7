"""Lifting (outlier rejection counted pixel by pixel) and exact endpoint snapping."""

from __future__ import annotations

import numpy as np
import pytest

from wireframe100k import cameras
from wireframe100k.cameras import Camera
from wireframe100k.curves import Ellipse, Line
from wireframe100k.eval.metrics import nearest_distances
from wireframe100k.fit import FitSettings
from wireframe100k.fit.lift import ViewInput, lift_views
from wireframe100k.fit.snap import snap_endpoints


def _inputs(model):
    return [ViewInput(v.index, v.depth, v.fg, v.camera, v.yx, v.ids) for v in model.views]


def test_depth_zero_and_behind_edge_pixels_are_not_lifted():
    """A fronto-parallel step: depth 2 m left of column 20, 3 m right of it, nothing in column 30+.
    A row of curve pixels across it keeps exactly the near side, the far side beyond the window,
    and nothing where depth is 0."""
    W, H = 40, 10
    K = cameras.intrinsics(W, H, 50.0)
    cam = Camera(K=K, w2c=np.eye(4), width=W, height=H)
    depth = np.full((H, W), 2.0, np.float32)
    depth[:, 20:] = 3.0
    depth[:, 30:] = 0.0
    yx = np.stack([np.full(W, 5), np.arange(W)], axis=1).astype(np.uint16)
    view = ViewInput(0, depth, np.ones((H, W), bool), cam, yx, np.zeros(W, np.uint16))
    lifted = lift_views([view], FitSettings(depth_window_px=1))
    st = lifted.stats
    assert st["pixels"] == 40 and st["off_surface"] == 10
    assert st["behind_edge"] == 1  # column 20 sees the near side (column 19) in its window
    pts = lifted.instances[0].points
    assert len(pts) == 29
    z = pts[:, 2]
    assert np.sum(z == 2.0) == 20 and np.sum(z == 3.0) == 9
    # Back-projection: pixel (x, 5) at depth z is z * K^-1 (x, 5, 1).
    np.testing.assert_allclose(pts[0], 2.0 * np.linalg.inv(K) @ [0, 5, 1])


@pytest.mark.slow
def test_kept_lifts_lie_on_their_curves(scene):
    lifted = lift_views(_inputs(scene), FitSettings())
    gt = scene.curves.by_id()
    u = lifted.unit
    assert 2e-3 < u < 5e-3  # a pixel at ~2.5 m with f = 703 px
    assert lifted.stats["behind_edge"] > 0.1 * lifted.stats["pixels"]  # silhouettes see the ground
    for cid, inst in lifted.instances.items():
        if len(inst.points) < 20:
            continue
        d = nearest_distances(inst.points, gt[cid].sample(u / 4))
        assert np.quantile(d, 0.99) < 3 * u, cid


@pytest.mark.slow
def test_a_view_showing_another_curve_is_dropped_for_that_instance(scene):
    """Give the circle's id (20) to the pixels of a box edge (4) in one view: that view's lifts of
    "20" disagree with every other view, so the view is dropped for 20, 2D targets included."""
    v = next(v for v in scene.views if np.sum(v.ids == 20) > 50 and np.sum(v.ids == 4) > 50)
    ids = v.ids.copy()
    ids[v.ids == 20] = 9999
    ids[v.ids == 4] = 20
    views = [ViewInput(w.index, w.depth, w.fg, w.camera, w.yx, ids if w is v else w.ids) for w in scene.views]
    lifted = lift_views(views, FitSettings())
    pos = scene.views.index(v)
    inst = lifted.instances[20]
    assert pos not in inst.pixels and pos not in set(inst.point_views.tolist())
    assert len(inst.pixels) >= 3  # the other views still see the circle
    d = nearest_distances(inst.points, scene.curves.by_id()[20].sample(1e-3))
    assert d.max() < 3 * lifted.unit


def test_snap_merges_corners_and_prefers_arc_ends():
    corner = np.array([0.0, 0.0, 0.0])
    lines = [Line(id=0, p0=corner + [0.002, 0, 0], p1=[1, 0, 0]),
             Line(id=1, p0=[0, 1, 0], p1=corner + [0, -0.001, 0.001]),
             Line(id=2, p0=corner + [0, 0.001, 0], p1=[0, 0, 1])]
    arc = Ellipse(id=3, center=[2, 0, 0], normal=[0, 0, 1.0], major=[1.0, 0, 0], a=0.5, b=0.5, t0=0.0, t1=np.pi)
    to_arc = Line(id=4, p0=[2.503, 0.0, 0.0], p1=[3, 0, 0])       # near the arc's start (2.5, 0, 0)
    circle = Ellipse(id=5, center=[1, 0, 0], normal=[0, 0, 1.0], major=[1.0, 0, 0], a=0.001, b=0.001)
    tiny = Line(id=6, p0=[5, 5, 5], p1=[5.001, 5, 5])             # both ends within the radius
    out = snap_endpoints(lines + [arc, to_arc, circle, tiny], radius=0.005)
    ends = [out[0].p0, out[1].p1, out[2].p0]
    assert all(np.array_equal(e, ends[0]) for e in ends)
    np.testing.assert_allclose(ends[0], np.mean([lines[0].p0, lines[1].p1, lines[2].p0], axis=0), atol=1e-15)
    np.testing.assert_allclose(out[4].p0, arc.endpoints()[0], atol=1e-12)
    assert out[3] is arc and out[5] is circle
    np.testing.assert_array_equal(out[6].p0, tiny.p0)
    np.testing.assert_array_equal(out[0].p1, [1, 0, 0])  # far ends stay
