"""Shared pieces of the render tests: tiny real renders with one module-wide worker."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest
import trimesh

from wireframe100k.recipe import Recipe


def normalised(mesh: trimesh.Trimesh, size: float = 1.0) -> trimesh.Trimesh:
    """``mesh`` in the world frame of docs/format.md section 1: largest side ``size``, box centre on the Z
    axis, bottom on z = 0."""
    mesh = mesh.copy()
    lo, hi = mesh.bounds
    mesh.apply_translation(-np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]]))
    mesh.apply_scale(size / float(np.max(hi - lo)))
    return mesh


def tiny_recipe(**sections) -> Recipe:
    """Fast settings: few samples, no adaptive sampling, the cheap single-scattering sky."""
    base = {"views": {"count": 3, "width": 64, "height": 64},
            "render": {"samples": 1, "adaptive_threshold": 0.0, "max_bounces": 1},
            "lighting": {"sky_type": "SINGLE_SCATTERING"}}
    for k, v in sections.items():
        base[k] = {**base.get(k, {}), **v}
    return Recipe(name="render-test").with_overrides(**base)


@pytest.fixture(scope="module")
def worker():
    pytest.importorskip("bpy")
    from wireframe100k.render import RenderWorker

    with RenderWorker(tiny_recipe().render, threads=2) as w:
        yield w


@pytest.fixture(scope="session")
def box_ply(tmp_path_factory):
    path = tmp_path_factory.mktemp("meshes") / "box.ply"
    normalised(trimesh.creation.box((1.0, 0.6, 0.45))).export(path)
    return path


def _scene_conftest():
    """tests/scene/conftest.py by path (it writes asset caches), whatever the test packages are."""
    scene_conftest = Path(__file__).parents[1] / "scene" / "conftest.py"
    spec = importlib.util.spec_from_file_location("_scene_conftest", scene_conftest)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture
def asset_cache(tmp_path):
    return _scene_conftest().write_asset_cache(tmp_path / "assets")
