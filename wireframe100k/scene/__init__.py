"""Scene randomisation (numpy only): cameras, lighting, materials, ground and the asset library.

``sample_scene(recipe, model_id, bbox, assets=None) -> dict`` is the content of ``scene.json``;
``cameras_from_scene(scene)`` its cameras. The renderer (``wireframe100k.render``) builds exactly
what the dict says and draws nothing itself.
"""

from .assets import Asset, AssetLibrary, asset_split, load_library
from .poses import cameras_from_transforms, sample_cameras, unit_cube_transform
from .sample import SCENE_SCHEMA, cameras_from_scene, render_settings, sample_scene

__all__ = ["Asset", "AssetLibrary", "asset_split", "load_library", "cameras_from_transforms",
           "sample_cameras", "unit_cube_transform", "SCENE_SCHEMA", "cameras_from_scene",
           "render_settings", "sample_scene"]
