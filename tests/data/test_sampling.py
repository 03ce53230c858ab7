"""Curve-biased point sampling, numpy and torch."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.ndimage import distance_transform_edt

from wireframe100k.data import sample_points


def curve_image(h=40, w=60):
    m = np.zeros((h, w), bool)
    m[10, 5:50] = True       # a horizontal segment
    m[15:35, 40] = True      # a vertical one
    return m


def check(mask, yx, near, n, ratio, radius, valid=None):
    yx, near = np.asarray(yx), np.asarray(near)
    assert yx.shape == (n, 2) and near.shape == (n,)
    assert near.sum() == round(ratio * n)
    dist = distance_transform_edt(~mask)
    d = dist[yx[:, 0], yx[:, 1]]
    assert (d[near] <= radius).all()
    if valid is not None:
        assert valid[yx[:, 0], yx[:, 1]].all()
    band = dist <= radius
    per_pixel_band = near.sum() / band.sum()
    per_pixel_rest = (~near).sum() / mask.size
    assert per_pixel_band > 5 * per_pixel_rest  # denser on and around curves


@pytest.mark.parametrize("backend", ["numpy", "torch"])
def test_ratio_radius_density_and_seeding(backend):
    mask = curve_image()
    n, ratio, r = 2000, 0.6, 2

    def draw(seed, **kw):
        if backend == "numpy":
            return sample_points(mask, n, generator=np.random.default_rng(seed), curve_ratio=ratio, radius=r, **kw)
        g = torch.Generator().manual_seed(seed)
        kw = {k: torch.from_numpy(v) for k, v in kw.items()}
        yx, near = sample_points(torch.from_numpy(mask), n, generator=g, curve_ratio=ratio, radius=r, **kw)
        assert yx.dtype == torch.int64 and near.dtype == torch.bool
        return yx.numpy(), near.numpy()

    yx, near = draw(1)
    check(mask, yx, near, n, ratio, r)
    assert np.array_equal(draw(1)[0], yx) and not np.array_equal(draw(2)[0], yx)
    # the uniform part covers the image
    assert len(np.unique(yx[~near][:, 0] // 10)) == 4 and len(np.unique(yx[~near][:, 1] // 10)) == 6
    valid = np.zeros_like(mask)
    valid[:, :30] = True
    yx, near = draw(3, valid=valid)
    check(mask, yx, near, n, ratio, r, valid=valid)


@pytest.mark.parametrize("backend", ["numpy", "torch"])
def test_batched_and_empty_images(backend):
    masks = np.zeros((2, 3, 20, 30), bool)
    masks[0, 1, 5, 3:20] = True
    if backend == "numpy":
        yx, near = sample_points(masks, 100, generator=np.random.default_rng(0), curve_ratio=0.5, radius=0)
    else:
        yx, near = sample_points(torch.from_numpy(masks), 100, generator=torch.Generator().manual_seed(0),
                                 curve_ratio=0.5, radius=0)
        yx, near = yx.numpy(), near.numpy()
    assert yx.shape == (2, 3, 100, 2) and near.shape == (2, 3, 100)
    assert near[0, 1].sum() == 50 and near.sum() == 50  # images without curves: all uniform
    on = near[0, 1]
    assert (yx[0, 1][on, 0] == 5).all() and ((yx[0, 1][on, 1] >= 3) & (yx[0, 1][on, 1] < 20)).all()
    assert (yx[..., 0] < 20).all() and (yx[..., 1] < 30).all() and (yx >= 0).all()
