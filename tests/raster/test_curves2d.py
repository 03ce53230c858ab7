"""Vector labels: each view's visible curve pieces as subpixel 2D polylines (vNNN.curves2d.npz),
whose band of width ``width_px`` is the mask; read back by the loader and drawn by ``show``."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from wireframe100k import layout
from wireframe100k.cli import main
from wireframe100k.data import read_model
from wireframe100k.raster import scenes, write_model_masks
from wireframe100k.raster.sheet import view_grid
from wireframe100k.recipe import MaskConfig

CFG = MaskConfig()


@pytest.fixture(scope="module")
def model_dir(tmp_path_factory):
    mesh, curves = scenes.step_block()
    cams = scenes.orbit_cameras(3, [0, 0, 0.3], distance=2.2, width=160, height=160)
    d = tmp_path_factory.mktemp("c2d") / "step"
    scenes.write_model_folder(d, "step", mesh, curves, cams)
    write_model_masks(d, CFG)
    return d


def _band(pieces, W, H, radius):
    """Pixels (H, W) whose centre is within ``radius`` of the polylines, and the distance map."""
    pts = []
    for p in pieces:
        for a, b in zip(p[:-1], p[1:]):
            n = max(2, int(np.ceil(np.linalg.norm(b - a) / 0.01)) + 1)
            pts.append(a + np.linspace(0, 1, n)[:, None] * (b - a))
    ys, xs = np.mgrid[0:H, 0:W]
    d = cKDTree(np.concatenate(pts)).query(np.stack([xs.ravel(), ys.ravel()], 1).astype(float))[0].reshape(H, W)
    return d <= radius, d


def test_masks_are_the_band_of_the_polylines(model_dir):
    model = read_model(model_dir, "step")
    total = 0
    for v in model.views:
        ids, offsets, uv = layout.read_curves2d(model_dir / layout.view_name(v.index, layout.CURVES2D_SUFFIX))
        assert set(np.unique(ids).tolist()) == set(v.visible) and uv.dtype == np.float32
        assert sorted(v.curves2d) == sorted(v.visible)
        for cid, pieces in v.curves2d.items():
            band, dist = _band(pieces, v.camera.width, v.camera.height, CFG.width_px / 2)
            mask = np.zeros_like(band)
            sel = v.ids == cid
            mask[v.yx[sel, 0], v.yx[sel, 1]] = True
            differ = band ^ mask
            # only pixel centres within rounding of the band's edge differ
            assert np.all(np.abs(dist[differ] - CFG.width_px / 2) < 0.06), cid
            assert differ.sum() <= 0.05 * mask.sum() + 2  # ties: centres exactly on an axis-aligned edge
            total += int(mask.sum())
    assert total > 2000


def test_show_draws_the_polylines(model_dir, tmp_path):
    model = read_model(model_dir, "step")
    with_lines = view_grid(model, thumb=160)
    for v in model.views:
        v.curves2d = None
    without = view_grid(model, thumb=160)
    changed = np.any(with_lines != without, axis=2)
    assert changed.sum() > 500
    # the white lines lie on the curves: every changed pixel of view 0 is near a mask pixel
    v0 = read_model(model_dir, "step").views[0]
    near = cKDTree(v0.yx[:, ::-1].astype(float)).query(np.argwhere(changed[:160, :160])[:, ::-1].astype(float))[0]
    assert np.all(near <= 2.5)  # anti-aliasing reaches a pixel beyond the line
    assert main(["show", str(model_dir), "--out", str(tmp_path / "sheet.png"), "--thumb", "160"]) == 0
