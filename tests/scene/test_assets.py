"""The asset library: pinned lists (names, files, sha256, split), what a cache holds, held-out splits,
the HDRIs embedded in bpy, and errors for missing or altered files before anything renders."""

from __future__ import annotations

import hashlib
import json
import shutil

import pytest

from wireframe100k import layout
from wireframe100k.errors import RecipeError, RenderError
from wireframe100k.recipe import Recipe, parse_recipe
from wireframe100k.scene import AssetLibrary, assign_splits, bpy_datafiles, load_library, sample_scene
from wireframe100k.scene.assets import CACHE_ENV

from .conftest import cache_assets, pin, write_asset_cache

BBOX = [[-0.5, -0.4, 0.0], [0.5, 0.4, 0.3]]
ALL_ASSETS = {"lighting": {"hdri_probability": 1.0},
              "materials": {"texture_probability": 1.0, "texture_kinds": ["image"]},
              "ground": {"texture_probability": 1.0, "image_probability": 1.0}}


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


def test_held_out_splits_by_name_hash_with_one_of_each():
    names = [f"asset_{i:04d}" for i in range(4000)]
    splits = assign_splits(names, 0.1, 0.15)
    assert splits == assign_splits(list(reversed(names)), 0.1, 0.15)  # the order given does not matter
    got = list(splits.values())
    assert got.count("val") == 400 and got.count("test") == 600
    # Few assets: val and test still get one each (the ambientCG manifest's 8 textures would get
    # none in test by a plain hash cut), and the rest stays train.
    few = assign_splits([f"t{i}" for i in range(8)], 0.1, 0.1)
    assert sorted(few.values()) == ["test"] + ["train"] * 6 + ["val"]
    assert set(assign_splits(["a", "b"], 0.1, 0.1).values()) == {"train"}
    assert set(assign_splits(names[:50], 0.0, 0.0).values()) == {"train"}


def test_pinned_list_records_checksums_and_splits(asset_cache, tmp_path):
    data = json.loads(pin(asset_cache, tmp_path / "p.json", 0.34, 0.34).read_text())
    assert data["schema"] == "wireframe100k.assets.pinned/1" and data["root"] == "cache"
    by_name = {a["name"]: a for a in data["assets"]}
    assert by_name["checker_png"]["sha256"]["roughness"] == hashlib.sha256(
        (asset_cache / "textures/checker_png/roughness.png").read_bytes()).hexdigest()
    assert by_name["red_sky"]["split"] == "train"  # a kind with one asset keeps it for train
    assert sorted(by_name[n]["split"] for n in ("checker_png", "stripes_jpg")) == ["test", "val"]
    r = Recipe(name="x").with_overrides(assets=cache_assets(asset_cache, tmp_path / "p.json"))
    assert [a.name for a in r.assets.pinned] == ["red_sky", "checker_png", "stripes_jpg"]
    lib = load_library(r.assets)
    assert lib.for_split("train").names == {"red_sky"} and lib.for_split("test").textures[0].split == "test"


def test_two_caches_one_with_an_unlisted_asset_give_the_same_scene(tmp_path):
    """Two machines, the same recipe: one cache also holds assets the list does not name."""
    a = write_asset_cache(tmp_path / "a")
    listed = pin(a, tmp_path / "pinned.json")
    b = tmp_path / "b"
    shutil.copytree(a, b)
    shutil.copy(b / "hdris" / "red_sky.hdr", b / "hdris" / "aaa_extra_sky.hdr")
    shutil.copytree(b / "textures" / "checker_png", b / "textures" / "aaa_extra_texture")
    recipe = Recipe(name="x", seed=3).with_overrides(assets={"library": str(listed)}, **ALL_ASSETS)
    scenes = [sample_scene(recipe, f"m{i}", BBOX, assets=load_library(recipe.assets, cache_dir=str(cache)))
              for cache in (a, b) for i in range(6)]
    assert [layout.encode_json(s) for s in scenes[:6]] == [layout.encode_json(s) for s in scenes[6:]]
    assert {s["lighting"]["hdri"]["name"] for s in scenes} == {"red_sky"}
    assert {s["material"]["texture"]["image"]["name"] for s in scenes} <= {"checker_png", "stripes_jpg"}
    # The cache may also come from the environment: the same scene again.
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv(CACHE_ENV, str(b))
        assert layout.encode_json(sample_scene(recipe, "m0", BBOX)) == layout.encode_json(scenes[0])


def test_listed_file_missing_or_altered_fails_before_any_render(asset_cache, pinned_assets):
    recipe = Recipe(name="x").with_overrides(assets=pinned_assets)
    tex = asset_cache / "textures" / "stripes_jpg" / "color.jpg"
    tex.write_bytes(tex.read_bytes() + b"\0")
    with pytest.raises(RenderError, match="has sha256 .* the list says") as e:
        sample_scene(recipe, "m", BBOX)
    assert str(tex) in str(e.value) and str(e.value).startswith("[scene]")
    tex.unlink()
    with pytest.raises(RenderError, match="pinned asset file missing") as e:
        sample_scene(recipe, "m", BBOX)
    assert str(tex) in str(e.value)
    with pytest.raises(RenderError, match="neither assets.cache_dir"):
        load_library(recipe.assets.model_copy(update={"cache_dir": None}))


def test_the_embedded_hdris_of_bpy_are_the_default():
    pytest.importorskip("bpy")  # present only where the render extra is installed
    cfg = Recipe(name="x").assets
    assert cfg.library == "embedded" and cfg.root == "bpy_datafiles"
    names = {"city", "courtyard", "forest", "interior", "night", "studio", "sunrise", "sunset"}
    assert {a.name for a in cfg.pinned} == names
    lib = load_library(cfg)  # every checksum matches the installed bpy
    assert lib.root == bpy_datafiles() and (lib.root / "studiolights" / "world" / "license.txt").is_file()
    assert len(lib.for_split("train").hdris) == 6
    assert lib.for_split("val").names == {"courtyard"} and lib.for_split("test").names == {"forest"}
    drawn = {sample_scene(Recipe(name="x").with_overrides(assets={"split": "test"}, **ALL_ASSETS), f"m{i}",
                          BBOX)["lighting"]["hdri"]["name"] for i in range(5)}
    assert drawn == {"forest"}


def test_the_list_is_part_of_the_recipe(tmp_path, asset_cache):
    listed = pin(asset_cache, tmp_path / "p.json")
    r = Recipe(name="x").with_overrides(assets={"library": str(listed)})
    data = json.loads(listed.read_text())
    data["assets"][0]["sha256"]["hdri"] = "0" * 64
    listed.write_text(json.dumps(data))
    assert Recipe(name="x").with_overrides(assets={"library": str(listed)}).hash != r.hash
    assert Recipe(name="x").with_overrides(assets={"library": "none"}).assets.pinned == ()
    with pytest.raises(RecipeError, match="pinned asset list .* not found"):
        parse_recipe({"name": "x", "assets": {"library": str(tmp_path / "nope.json")}})
    (tmp_path / "bad.json").write_text(json.dumps({"schema": "wireframe100k.assets/1", "assets": []}))
    with pytest.raises(RecipeError, match="is not a wireframe100k.assets.pinned/1 list"):
        parse_recipe({"name": "x", "assets": {"library": str(tmp_path / "bad.json")}})
    data["assets"].append(data["assets"][0])
    listed.write_text(json.dumps(data))
    with pytest.raises(RecipeError, match="red_sky more than once"):
        parse_recipe({"name": "x", "assets": {"library": str(listed)}})
