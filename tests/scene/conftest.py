"""An asset cache written by the test itself (a Radiance .hdr, which OpenCV writes, and textures) and
its pinned list."""

from __future__ import annotations

import cv2
import numpy as np
import pytest


def write_asset_cache(root, hdri_rgb=(2.0, 0.15, 0.1)):
    """A cache with one HDRI ``red_sky`` of constant linear colour ``hdri_rgb`` and two
    textures, ``checker_png`` (colour + roughness) and ``stripes_jpg`` (colour only)."""
    (root / "hdris").mkdir(parents=True)
    hdr = np.ones((16, 32, 3), np.float32) * np.float32(hdri_rgb)[::-1]  # OpenCV is BGR
    assert cv2.imwrite(str(root / "hdris" / "red_sky.hdr"), hdr)
    tex = root / "textures" / "checker_png"
    tex.mkdir(parents=True)
    yy, xx = np.mgrid[:32, :32]
    checker = (((yy // 8 + xx // 8) % 2) * 200 + 30).astype(np.uint8)
    assert cv2.imwrite(str(tex / "color.png"), np.dstack([checker, checker // 2, checker]))
    assert cv2.imwrite(str(tex / "roughness.png"), 255 - checker)
    tex = root / "textures" / "stripes_jpg"
    tex.mkdir(parents=True)
    assert cv2.imwrite(str(tex / "color.jpg"), np.dstack([(xx % 8 < 4) * 255] * 3).astype(np.uint8))
    return root


def pin(cache, list_path, val_fraction=0.0, test_fraction=0.0):
    """The pinned list of everything in ``cache`` (all train by default), written to ``list_path``."""
    from wireframe100k.scene import pin_cache

    pin_cache(cache, list_path, val_fraction, test_fraction, source="test")
    return list_path


def cache_assets(cache, list_path) -> dict:
    """A recipe's ``assets`` section for a cache and its pinned list."""
    return {"library": str(list_path), "cache_dir": str(cache)}


@pytest.fixture
def asset_cache(tmp_path):
    return write_asset_cache(tmp_path / "assets")


@pytest.fixture
def pinned_assets(asset_cache, tmp_path):
    """The ``assets`` section of a recipe drawing from ``asset_cache``'s pinned list (all train)."""
    return cache_assets(asset_cache, pin(asset_cache, tmp_path / "pinned.json"))
