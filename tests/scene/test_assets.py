"""The asset library: what a cache holds, held-out splits by name hash, required assets."""

from __future__ import annotations

import pytest

from wireframe100k.errors import RenderError
from wireframe100k.recipe import AssetsConfig
from wireframe100k.scene import AssetLibrary, asset_split, load_library


def test_scan_lists_what_is_present(asset_cache):
    (asset_cache / "hdris" / "notes.txt").write_text("not an image")
    (asset_cache / "hdris" / ".partial.hdr").write_bytes(b"")
    (asset_cache / "textures" / "no_colour_map").mkdir()
    (asset_cache / "textures" / "no_colour_map" / "roughness.png").write_bytes(b"")
    lib = AssetLibrary.scan(asset_cache)
    assert [a.name for a in lib.hdris] == ["red_sky"]
    assert lib.hdris[0].files == {"hdri": "hdris/red_sky.hdr"} and lib.hdris[0].kind == "hdri"
    assert [(a.name, a.files) for a in lib.textures] == [
        ("checker_png", {"color": "textures/checker_png/color.png",
                         "roughness": "textures/checker_png/roughness.png"}),
        ("stripes_jpg", {"color": "textures/stripes_jpg/color.jpg"})]
    assert lib.names == {"red_sky", "checker_png", "stripes_jpg"}
    assert AssetLibrary.scan(asset_cache / "nowhere").names == set()


def test_held_out_split_is_a_stable_hash_of_the_name():
    names = [f"asset_{i:04d}" for i in range(4000)]
    splits = [asset_split(n, 0.1, 0.15) for n in names]
    assert splits == [asset_split(n, 0.1, 0.15) for n in names]
    assert 0.08 < splits.count("val") / 4000 < 0.12 and 0.13 < splits.count("test") / 4000 < 0.17
    # A larger val share keeps every val asset in val (the hash is fixed; only the cut moves).
    assert all(asset_split(n, 0.2, 0.0) == "val" for n, s in zip(names, splits) if s == "val")
    assert asset_split("studio_small_08", 0.0, 0.0) == "train"


def test_for_split_keeps_only_that_split(asset_cache):
    lib = AssetLibrary.scan(asset_cache, val_fraction=0.5, test_fraction=0.5)
    parts = [lib.for_split(s) for s in ("train", "val", "test")]
    assert parts[0].names == set()
    assert parts[1].names | parts[2].names == lib.names and not parts[1].names & parts[2].names
    with pytest.raises(ValueError):
        lib.for_split("dev")


def test_required_assets_must_be_present(asset_cache):
    cfg = AssetsConfig(cache_dir=str(asset_cache), required=["red_sky", "checker_png"])
    assert load_library(cfg).names >= {"red_sky", "checker_png"}
    with pytest.raises(RenderError, match="missing from the asset cache: blue_sky, wood_01") as e:
        load_library(cfg.model_copy(update={"required": ["wood_01", "red_sky", "blue_sky"]}))
    assert str(asset_cache) in str(e.value)
    with pytest.raises(RenderError, match="assets.cache_dir is unset"):
        load_library(AssetsConfig(required=["red_sky"]))


def test_recipe_refuses_more_than_everything_held_out():
    from wireframe100k.errors import RecipeError
    from wireframe100k.recipe import parse_recipe

    with pytest.raises(RecipeError, match="at most 1"):
        parse_recipe({"name": "x", "assets": {"val_fraction": 0.6, "test_fraction": 0.6}})
