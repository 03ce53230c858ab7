"""An asset cache written by the test itself: a Radiance .hdr (OpenCV writes them) and textures."""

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


@pytest.fixture
def asset_cache(tmp_path):
    return write_asset_cache(tmp_path / "assets")
