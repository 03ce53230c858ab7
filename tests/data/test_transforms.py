"""View warps keep the pixel-centre convention: a source pixel centre p lands at A p in every
array (RGB by interpolation, depth / fg / curve pixels by nearest), padding included."""

from __future__ import annotations

import numpy as np
import pytest

from wireframe100k.data.transforms import Augment, ViewWarp


def centroid(img):
    y, x = np.nonzero(img)
    w = img[y, x].astype(np.float64)
    return np.array([(x * w).sum() / w.sum(), (y * w).sum() / w.sum()])


@pytest.mark.parametrize("resized,offset,out", [
    ((96, 72), (0, 0), (96, 72)),     # x3 enlarge
    ((16, 12), (0, 0), (16, 12)),     # /2 shrink
    ((40, 30), (5, 3), (32, 24)),     # x1.25 then crop
    ((24, 18), (-4, -3), (32, 24)),   # x0.75 then pad
])
def test_a_pixel_lands_where_A_says(resized, offset, out):
    W, H = 32, 24
    warp = ViewWarp(W, H, resized, offset, out)
    A = warp.matrix
    p = np.array([13.0, 9.0])
    rgb = np.zeros((H, W, 3), np.uint8)
    rgb[9, 13] = 200
    q = (A @ [*p, 1])[:2]
    got = centroid(warp.rgb(rgb)[..., 0])
    if resized[0] >= W:  # bilinear: a tent about A p (sampled on the output grid)
        assert np.abs(got - q).max() <= 0.05
    else:  # area averaging: the pixel's footprint [p - 0.5, p + 0.5] shrinks around A p
        assert np.abs(got - q).max() <= 0.5
    fg = np.zeros((H, W), bool)
    fg[9, 13] = True
    m = warp.mask(fg)
    assert m.shape == (out[1], out[0]) and m.any()
    assert np.abs(centroid(m) - q).max() <= 0.5
    d = np.where(fg, 2.5, 0).astype(np.float32)
    assert np.array_equal(warp.depth(d) > 0, m) and set(np.unique(warp.depth(d))) <= {0.0, 2.5}
    yx, ids = warp.pixels(np.array([[9, 13]], np.uint16), np.array([4], np.uint16))
    lit = np.zeros_like(m)
    lit[yx[:, 0], yx[:, 1]] = True
    assert (ids == 4).all()
    if resized[0] >= W:
        assert np.array_equal(lit, m)  # enlarging: exactly nearest
    else:
        assert len(yx) == 1 and np.abs(yx[0, ::-1] - q).max() <= 0.5  # shrinking: never dropped


def test_padding_is_zero_and_pixels_outside_are_dropped():
    warp = ViewWarp(32, 24, (24, 18), (-4, -3), (32, 24))
    rgb = np.full((24, 32, 3), 255, np.uint8)
    out = warp.rgb(rgb)
    assert (out[:3] == 0).all() and (out[:, :4] == 0).all() and (out[3:21, 4:28] == 255).all()
    crop = ViewWarp(32, 24, (32, 24), (10, 0), (16, 24))
    yx, ids = crop.pixels(np.array([[0, 0], [0, 12], [0, 30]], np.uint16), np.array([1, 2, 3], np.uint16))
    assert yx.tolist() == [[0, 2]] and ids.tolist() == [2]


def test_plan_and_augment_checks():
    rng = np.random.default_rng(0)
    plans = [ViewWarp.plan(64, 48, (32, 40), Augment(scale=(0.5, 2.0), blur_p=1.0), rng) for _ in range(50)]
    assert all(p.out == (40, 32) for p in plans) and all(p.blur_sigma > 0 for p in plans)
    assert len({p.resized for p in plans}) > 10
    assert any(p.offset[0] < 0 for p in plans) and any(p.offset[0] > 0 for p in plans)
    assert ViewWarp.plan(64, 48).identity
    with pytest.raises(ValueError, match="scale"):
        Augment(scale=(2.0, 1.0))
    with pytest.raises(ValueError, match="generator"):
        ViewWarp.plan(64, 48, augment=Augment())
