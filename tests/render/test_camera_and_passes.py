"""Plain-numpy parts of the renderer: our K <-> Blender camera settings, and Blender's multilayer
EXR (written here with OpenEXR, named as Blender names its parts) -> RGB, depth, mask."""

from __future__ import annotations

import math

import numpy as np
import OpenEXR
import pytest

from wireframe100k.cameras import focal_from_fov, intrinsics
from wireframe100k.errors import RenderError
from wireframe100k.render import blender_camera_params, intrinsics_from_blender
from wireframe100k.render.passes import linear_to_srgb8, parse_blender_time, read_passes


@pytest.mark.parametrize("W,H,fx,fy,cx,cy", [
    (512, 512, 700.0, 700.0, 255.5, 255.5),
    (112, 80, 150.0, 150.0, 60.5, 37.0),
    (80, 112, 90.0, 90.0, 30.25, 70.0),
    (640, 480, 500.0, 520.0, 320.0, 250.0),
    (640, 480, 520.0, 500.0, 300.0, 230.0),
])
def test_k_to_blender_and_back_is_exact(W, H, fx, fy, cx, cy):
    K = intrinsics(W, H, fx, fy, cx, cy)
    p = blender_camera_params(K, W, H)
    assert p["sensor_fit"] == "HORIZONTAL" and min(p["pixel_aspect_x"], p["pixel_aspect_y"]) == 1.0
    np.testing.assert_allclose(intrinsics_from_blender(p, W, H), K, rtol=0, atol=1e-9)


def test_centred_camera_has_no_shift_and_the_textbook_lens():
    W = 512
    p = blender_camera_params(intrinsics(W, 384, focal_from_fov(math.radians(40), W)), W, 384)
    assert p["shift_x"] == p["shift_y"] == 0.0 and p["pixel_aspect_x"] == p["pixel_aspect_y"] == 1.0
    assert p["lens"] == pytest.approx(36.0 / (2 * math.tan(math.radians(20))))
    # Principal point one pixel right of centre: the window moves left by 1/W of its width.
    p = blender_camera_params(intrinsics(W, 384, 600.0, cx=(W - 1) / 2 + 1), W, 384)
    assert p["shift_x"] == pytest.approx(-1 / W)


def test_skewed_or_broken_k_refused():
    K = intrinsics(64, 64, 50.0)
    K[0, 1] = 0.5
    with pytest.raises(ValueError, match="fx, fy > 0"):
        blender_camera_params(K, 64, 64)
    with pytest.raises(ValueError):
        blender_camera_params(intrinsics(64, 64, -5.0), 64, 64)


def test_linear_to_srgb8():
    x = np.array([[[0.0, 1.0, 0.5], [0.0031308, -1.0, 7.0], [np.nan, 0.2140, 0.0015]]])
    np.testing.assert_array_equal(linear_to_srgb8(x), [[[0, 255, 188], [10, 0, 255], [0, 127, 5]]])


def test_parse_blender_time():
    assert parse_blender_time("00:01.50") == 1.5
    assert parse_blender_time("01:02:03.5") == 3723.5
    assert parse_blender_time("12.25") == 12.25
    with pytest.raises(ValueError):
        parse_blender_time("1m2s")


def _blender_like_exr(path, H=6, W=8, with_index=True):
    combined = np.zeros((H, W, 4), np.float32)
    combined[..., 0] = 1.0  # linear red
    depth = np.full((H, W), 1e10, np.float32)
    depth[2:4, 3:6] = 2.5
    depth[0, 0] = 7.0  # the ground
    index = np.zeros((H, W), np.float32)
    index[2:4, 3:6] = 1.0
    header = {"cycles.ViewLayer.synchronization_time": "00:00.25", "cycles.ViewLayer.render_time": "00:01.50"}
    parts = [OpenEXR.Part(header, {"ViewLayer.Combined": combined}, name="ViewLayer.Combined"),
             OpenEXR.Part({}, {"ViewLayer.Depth.Z": depth}, name="ViewLayer.Depth")]
    if with_index:
        parts.append(OpenEXR.Part({}, {"ViewLayer.Object Index.X": index}, name="ViewLayer.Object Index"))
    with OpenEXR.File(parts) as f:
        f.write(str(path))


def test_read_passes_of_a_multipart_exr(tmp_path):
    _blender_like_exr(tmp_path / "r.exr")
    p = read_passes(tmp_path / "r.exr")
    assert p["rgb"].shape == (6, 8, 3) and (p["rgb"] == [255, 0, 0]).all()
    assert p["depth"].dtype == np.float32
    assert p["depth"][2, 3] == 2.5 and p["depth"][0, 0] == 7.0 and p["depth"][5, 7] == 0.0  # no hit
    assert p["fg"].sum() == 6 and p["fg"][2:4, 3:6].all()
    assert (p["cycles_sync"], p["cycles_render"]) == (0.25, 1.5)


def test_read_passes_names_what_is_missing(tmp_path):
    _blender_like_exr(tmp_path / "r.exr", with_index=False)
    with pytest.raises(RenderError, match="no 'Object Index.X' pass"):
        read_passes(tmp_path / "r.exr")
    (tmp_path / "bad.exr").write_bytes(b"not an exr")
    with pytest.raises(RenderError, match="cannot read"):
        read_passes(tmp_path / "bad.exr")


def test_worker_without_bpy_says_what_to_install(monkeypatch):
    import importlib.util

    from wireframe100k.recipe import RenderConfig
    from wireframe100k.render import RenderWorker

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "bpy" else real(name, *a))
    with RenderWorker(RenderConfig()) as w, pytest.raises(RenderError, match="pip install bpy"):
        w.render("mesh.ply", {}, "out")
