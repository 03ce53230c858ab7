"""Shared numpy modules: cameras, the per-model file layout, recipes and per-model seeding."""


import numpy as np
import pytest

from wireframe100k import cameras, layout
from wireframe100k.errors import RecipeError
from wireframe100k.recipe import Recipe, load_recipe, model_rng, parse_recipe


def test_look_at_projects_target_to_principal_point():
    K = cameras.intrinsics(64, 48, fx=50.0)
    assert K[0, 2] == 31.5 and K[1, 2] == 23.5
    w2c = cameras.look_at([2.0, -1.0, 1.5], [0.0, 0.0, 0.3])
    uv, z = cameras.project(np.array([[0.0, 0.0, 0.3]]), K, w2c)
    assert np.allclose(uv, [[31.5, 23.5]]) and z[0] == pytest.approx(np.linalg.norm([2, -1, 1.2]))
    # world up projects upwards in the image (y down): a point above the target has smaller y
    uv_up, _ = cameras.project(np.array([[0.0, 0.0, 0.5]]), K, w2c)
    assert uv_up[0, 1] < 23.5 and abs(uv_up[0, 0] - 31.5) < 1e-9
    assert np.allclose(cameras.camera_center(w2c), [2.0, -1.0, 1.5])


def test_backproject_inverts_project(rng):
    K = cameras.intrinsics(32, 32, fx=30.0)
    w2c = cameras.look_at([1.0, 2.0, 3.0], [0, 0, 0], roll=0.3)
    pts = rng.normal(scale=0.3, size=(50, 3))
    uv, z = cameras.project(pts, K, w2c)
    assert np.allclose(cameras.pixels_to_world(uv, z, K, w2c), pts)


def test_opengl_conversion_roundtrip_and_axes():
    w2c = cameras.look_at([0.0, -3.0, 0.0], [0, 0, 0])
    c2w = cameras.w2c_to_c2w_opengl(w2c)
    # OpenGL camera looks along -z: its -z axis points from the eye to the target (+y world)
    assert np.allclose(-c2w[:3, 2], [0, 1, 0]) and np.allclose(c2w[:3, 1], [0, 0, 1])
    assert np.allclose(cameras.c2w_opengl_to_w2c(c2w), w2c)
    assert cameras.fov_from_focal(cameras.focal_from_fov(0.7, 100), 100) == pytest.approx(0.7)


def test_points_behind_camera_are_nan():
    w2c = cameras.look_at([0, 0, 1.0], [0, 0, 0], up=(0, 1, 0))
    uv, z = cameras.project(np.array([[0, 0, 2.0]]), cameras.intrinsics(8, 8, 8.0), w2c)
    assert z[0] < 0 and np.isnan(uv).all()


def test_layout_files_roundtrip_and_are_deterministic(tmp_path, rng):
    rgb = rng.integers(0, 256, size=(12, 16, 3), dtype=np.uint8)
    depth = rng.random((12, 16), dtype=np.float32)
    fg = depth > 0.5
    yx = np.array([[3, 4], [1, 2], [1, 2]])
    ids = np.array([5, 2, 5])
    layout.write_rgb(tmp_path / "a.png", rgb)
    layout.write_depth(tmp_path / "d.exr", depth)
    layout.write_fg(tmp_path / "f.png", fg)
    layout.write_curve_pixels(tmp_path / "c.npz", yx, ids)
    assert np.array_equal(layout.read_rgb(tmp_path / "a.png"), rgb)
    assert np.array_equal(layout.read_depth(tmp_path / "d.exr"), depth)
    assert np.array_equal(layout.read_fg(tmp_path / "f.png"), fg)
    ryx, rid = layout.read_curve_pixels(tmp_path / "c.npz")
    assert rid.tolist() == [2, 5, 5] and ryx.tolist() == [[1, 2], [1, 2], [3, 4]]
    first = (tmp_path / "c.npz").read_bytes()
    layout.write_curve_pixels(tmp_path / "c.npz", yx[::-1], ids[::-1])
    assert (tmp_path / "c.npz").read_bytes() == first
    q, masks = layout.instance_masks(ryx, rid, 12, 16)
    assert q.tolist() == [2, 5] and masks.sum(axis=(1, 2)).tolist() == [1, 2]
    assert not list(tmp_path.glob(".*tmp*"))


def test_layout_errors_name_the_file(tmp_path):
    with pytest.raises(layout.LayoutError, match="missing"):
        layout.read_depth(tmp_path / "nope.exr")
    (tmp_path / "bad.exr").write_bytes(b"not an exr")
    with pytest.raises(layout.LayoutError, match=r"bad\.exr: not a readable EXR"):
        layout.read_depth(tmp_path / "bad.exr")


def test_recipes_in_repo_validate():
    from pathlib import Path

    for path in sorted((Path(__file__).parents[1] / "recipes").glob("*.yaml")):
        r = load_recipe(path)
        assert r.name == path.stem


def test_recipe_errors_name_key_and_allowed_values(tmp_path):
    with pytest.raises(RecipeError, match=r"views\.cout: unknown key"):
        parse_recipe({"name": "x", "views": {"cout": 3}})
    with pytest.raises(RecipeError, match=r"masks\.curves: Input should be 'sharp', 'non_seam' or 'all'"):
        parse_recipe({"name": "x", "masks": {"curves": "some"}})
    with pytest.raises(RecipeError, match="source.path is required"):
        parse_recipe({"name": "x", "source": {"kind": "abc"}})
    p = tmp_path / "r.yaml"
    p.write_text("name: [unclosed")
    with pytest.raises(RecipeError, match="not valid YAML"):
        load_recipe(p)


def test_model_rng_depends_on_seed_and_id_only():
    a = model_rng(1, "m1").random(3)
    assert np.array_equal(a, model_rng(1, "m1").random(3))
    assert not np.array_equal(a, model_rng(2, "m1").random(3))
    assert not np.array_equal(a, model_rng(1, "m2").random(3))
    assert not np.array_equal(a, model_rng(1, "m1", "cameras").random(3))
    r = Recipe(name="x")
    assert r.hash == Recipe(name="x").hash != r.with_overrides(views={"count": 3}).hash
