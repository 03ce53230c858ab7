"""Framing: with the default recipe every sampled view holds the whole bounding box (1 m cube,
1 x 1 x 0.1 plate, 1 x 0.2 x 0.2 bar; 2,000 views each), the distance follows the bounding sphere
and the FOV, ``framing: free`` still crops, and ``in_frame`` / ``border_share`` say so."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wireframe100k.recipe import CameraConfig, Recipe, model_rng
from wireframe100k.scene import border_share, fit_distance, in_frame, sample_cameras, sample_scene

# Objects as the CAD stage normalises them: largest side 1 m, bottom on z = 0, centred on the Z axis.
SHAPES = {"cube": (1.0, 1.0, 1.0), "plate": (1.0, 1.0, 0.1), "bar": (1.0, 0.2, 0.2)}


def _bbox(size):
    x, y, z = size
    return np.array([[-x / 2, -y / 2, 0.0], [x / 2, y / 2, z]])


def _share_outside(cfg, size, width=512, height=512, models=40, views=50) -> float:
    """Share of views with a bbox corner outside the image: ``models`` x ``views`` views drawn
    as a build draws them (one generator per model)."""
    bbox, out = _bbox(size), 0
    for m in range(models):
        cams = sample_cameras(cfg, width, height, views, bbox, model_rng(0, f"m{m}", "cameras"))
        out += sum(not in_frame(c, bbox) for c in cams)
    return out / (models * views)


@pytest.mark.parametrize("shape", sorted(SHAPES))
def test_default_framing_keeps_every_corner_in_view(shape):
    assert _share_outside(CameraConfig(), SHAPES[shape]) == 0.0
    assert _share_outside(CameraConfig(), SHAPES[shape], 96, 64, models=8) == 0.0  # landscape too


def test_free_framing_crops_as_before():
    cfg = CameraConfig(framing="free")
    assert 0.3 < _share_outside(cfg, SHAPES["cube"]) < 0.5
    assert 0.15 < _share_outside(cfg, SHAPES["plate"]) < 0.3


def test_distance_follows_the_bounding_sphere_and_fov():
    cfg = CameraConfig(fov_deg=(30.0, 50.0), distance_scale=(1.0, 1.5), margin=0.1)
    bbox = _bbox(SHAPES["cube"])
    r = math.sqrt(3) / 2
    for v in sample_cameras(cfg, 64, 48, 200, bbox, np.random.default_rng(3)):
        d_fit = fit_distance(r, v["fov_deg"], 64, 48, 0.1)
        assert d_fit * (1 - 1e-9) <= v["distance"] <= 1.5 * d_fit * (1 + 1e-9)
        assert in_frame(v, bbox)
    # At the fitting distance the sphere's image is a disc of radius (1 - margin) x the half-height.
    d = fit_distance(r, 40.0, 64, 48, 0.1)
    f = 32 / math.tan(math.radians(20))
    assert f * math.tan(math.asin(r / d)) == pytest.approx(0.9 * 24)


def test_scene_records_in_frame_and_seeds():
    bbox = _bbox(SHAPES["cube"])
    whole = sample_scene(Recipe(name="x").with_overrides(assets={"library": "none"}), "m", bbox)
    free = sample_scene(Recipe(name="x").with_overrides(assets={"library": "none"},
                                                        cameras={"framing": "free"}), "m", bbox)
    assert whole["camera_source"] == {"kind": "sampled", "framing": "whole"}
    assert all(c["in_frame"] for c in whole["cameras"])
    assert not all(c["in_frame"] for c in free["cameras"])
    seeds = [c["seed"] for c in whole["cameras"]]
    assert len(set(seeds)) == len(seeds) and seeds == [c["seed"] for c in free["cameras"]]
    assert all(0 <= s < 2**31 for s in seeds)


def test_border_share():
    fg = np.zeros((8, 10), bool)
    fg[2:5, 3:6] = True
    assert border_share(fg) == 0.0
    fg[0, :] = True  # the top row: 10 of the 32 border pixels
    assert border_share(fg) == pytest.approx(10 / 32)
