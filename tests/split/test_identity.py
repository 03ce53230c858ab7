"""Shards known by their models, not their position (issue 14): a changed listing is reported and
rebuilds exactly the shards it touches; a moved source folder resumes without rebuilding."""

from __future__ import annotations

import json
import shutil

import pytest

from .conftest import SMOKE, cli, tiny_step_recipe

pytestmark = pytest.mark.slow


def _packed(split) -> list[str]:
    m = json.loads((split / "manifest.json").read_text())
    return [i for s in m["shards"] for i in s["model_ids"]]


def _mtimes(split) -> dict[str, int]:
    return {p.name: p.stat().st_mtime_ns for p in split.glob("shard-*.tar")}


def test_moved_source_resumes_and_changed_listing_rebuilds_exactly_its_shards(tmp_path):
    from wireframe100k.cad.procedural import generate_step

    src = tmp_path / "abc"
    src.mkdir()
    for name, seed in (("a", 1), ("b", 2), ("c", 4)):
        generate_step(seed, src / f"{name}.step")
    recipe = tmp_path / "r.yaml"
    recipe.write_text(tiny_step_recipe(src, name="identity", seed=3, models_per_shard=1))
    out = tmp_path / "split"
    cli("build", recipe, "--out", out, "--no-progress")
    assert _packed(out) == ["a", "b", "c"]
    first = _mtimes(out)

    # (d) the source moves: same content, another path given on the command line -> nothing rebuilt
    moved = tmp_path / "mnt" / "abc"
    moved.parent.mkdir()
    shutil.move(src, moved)
    p = cli("build", recipe, "--out", out, "--source-path", moved, "--no-progress")
    assert "built 0 shard(s), skipped 3 done" in p.stdout
    assert _mtimes(out) == first
    # ... while a content setting still makes it another recipe
    changed = tmp_path / "r2.yaml"
    changed.write_text(tiny_step_recipe(moved, name="identity", seed=4, models_per_shard=1))
    p = cli("build", changed, "--out", out, "--no-progress", check=False)
    assert p.returncode == 2 and "built from another recipe" in p.stderr

    # (a) one model removed: the build says so and refuses; with --replan it repacks only that shard
    (moved / "b.step").unlink()
    p = cli("build", recipe, "--out", out, "--source-path", moved, "--no-progress", check=False)
    assert p.returncode == 2 and "Traceback" not in p.stderr
    assert "1 model(s) removed (b) from shard(s) 1" in p.stderr and "--replan" in p.stderr
    assert _mtimes(out) == first
    p = cli("build", recipe, "--out", out, "--source-path", moved, "--replan", "--no-progress")
    assert "plan changed: 1 model(s) removed (b) from shard(s) 1" in p.stdout
    assert "built 1 shard(s), skipped 2 done; 0 model(s) ok, 0 failed" in p.stdout  # repacked, not rendered
    assert sorted(_packed(out)) == ["a", "c"] and len(_packed(out)) == 2
    after = _mtimes(out)
    assert after["shard-000000.tar"] == first["shard-000000.tar"]
    assert after["shard-000002.tar"] == first["shard-000002.tar"]
    m = json.loads((out / "manifest.json").read_text())
    assert m["complete"] and m["totals"]["models"] == 2 and m["shards"][1]["model_ids"] == []

    # one model added: it gets a new shard, nothing else moves
    generate_step(5, moved / "d.step")
    p = cli("build", recipe, "--out", out, "--source-path", moved, "--replan", "--no-progress")
    assert "1 model(s) added (d), for new shard(s) 3" in p.stdout
    assert "built 1 shard(s), skipped 3 done; 1 model(s) ok" in p.stdout
    assert sorted(_packed(out)) == ["a", "c", "d"] and len(_packed(out)) == 3
    assert {k: v for k, v in _mtimes(out).items() if k != "shard-000003.tar"} == after
    plan = json.loads((out / "_plan.json").read_text())
    assert plan["shards"] == [["a"], [], ["c"], ["d"]]
    assert "OK" in cli("verify", out, "--no-qa", "--json", tmp_path / "v.json").stdout.splitlines()[0]
    st = json.loads(cli("status", out, "--json").stdout)
    assert st["shards_done"] == 4 and st["complete"] and st["models"] == 3


def test_smoke_recipe_hash_ignores_locations():
    from wireframe100k.recipe import load_recipe

    r = load_recipe(SMOKE)
    moved = r.with_overrides(source={"path": "/elsewhere"}, assets={"cache_dir": "/cache"})
    assert moved.hash == r.hash and moved.with_overrides(seed=2).hash != r.hash
