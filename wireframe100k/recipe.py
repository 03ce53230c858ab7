"""Recipes (docs/format.md section 5): the whole description of a split, and the one place for defaults.

A recipe is YAML validated by the pydantic models below. Every stage takes the section it needs
(``recipe.cad``, ``recipe.render``, ``recipe.cameras``, ...), so a default lives here and nowhere
else. Unknown keys are refused, and a bad value names its key and the allowed values.

Randomness: ``model_rng(recipe.seed, model_id)`` is the only source of random numbers for a model.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Literal

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from .errors import RecipeError


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


def _range(lo: float, hi: float):
    return Field(default=(lo, hi), description="[min, max]")


class SourceConfig(_Section):
    """Where the models come from.

    - ``procedural``: cadquery parts, ids ``proc-<seed>`` for seeds ``first_seed .. first_seed+count-1``;
    - ``step_dir``: every ``*.step`` / ``*.stp`` under ``path``, id = file stem;
    - ``abc``: the ABC chunk layout under ``path`` (``<chunk>/<model id>/<model id>_<hash>_step_000.step``
      beside ``..._features_000.yml``), chunks listed in ``chunks``.
    """

    kind: Literal["procedural", "step_dir", "abc"] = "procedural"
    path: str | None = None
    count: int = Field(default=8, ge=1)
    first_seed: int = Field(default=0, ge=0)
    chunks: list[str] = Field(default_factory=list)
    ids_file: str | None = Field(default=None, description="a text file of model ids, one a line")
    limit: int | None = Field(default=None, ge=1, description="at most this many models")

    @model_validator(mode="after")
    def _needs_path(self):
        if self.kind in ("step_dir", "abc") and not self.path:
            raise ValueError(f"source.path is required when source.kind is {self.kind!r}")
        return self


class CadConfig(_Section):
    """B-rep reading, normalisation (docs/format.md section 1) and triangulation."""

    object_size: float = Field(default=1.0, gt=0, description="largest bbox side in the world, m")
    bezier_tolerance: float = Field(default=1e-4, gt=0, description="fraction of object size")
    mesh_linear_deflection: float = Field(default=5e-4, gt=0, description="fraction of object size")
    mesh_angular_deflection: float = Field(default=0.2, gt=0, description="radians")
    sharp_angle_deg: float = Field(default=10.0, gt=0, lt=180,
                                   description="dihedral angle above which an edge is a crease")
    sharp_source: Literal["auto", "geometry", "abc"] = Field(
        default="auto", description="auto: ABC's flags when its features file is beside the STEP")


class ViewsConfig(_Section):
    count: int = Field(default=50, ge=1, le=999)
    width: int = Field(default=512, ge=8, le=8192)
    height: int = Field(default=512, ge=8, le=8192)


class CameraConfig(_Section):
    """Camera sampling around the object's bounding-box centre (angles in degrees)."""

    distance: tuple[float, float] = _range(1.5, 3.5)
    elevation_deg: tuple[float, float] = _range(25.0, 65.0)
    roll_deg: tuple[float, float] = _range(0.0, 0.0)
    fov_deg: tuple[float, float] = Field(default=(40.0, 40.0), description="horizontal FOV range")
    stratified_azimuth: bool = True
    transforms_file: str | None = Field(default=None, description="explicit NeRF transforms.json")
    transforms_frame: Literal["world", "unit_cube"] = Field(
        default="world", description="frame of transforms_file's poses: the world frame, or the "
        "ABC-NEF unit cube (box scaled to largest side 1, centred at 0.5) as 'export nerf' writes")


class RenderConfig(_Section):
    engine: Literal["cycles"] = "cycles"
    device: Literal["cpu", "gpu", "auto"] = Field(default="cpu", description="auto: CUDA/OptiX if present")
    samples: int = Field(default=16, ge=1)
    adaptive_threshold: float = Field(default=0.05, ge=0, description="0 disables adaptive sampling")
    denoise: bool = False
    max_bounces: int = Field(default=4, ge=0)
    filter_width_px: float = Field(default=1.5, ge=0.01, le=10, description="Cycles pixel filter width "
                                   "(anti-aliasing of RGB; depth and index are sampled at pixel centres)")
    model_timeout_s: float = Field(default=0.0, ge=0, description="a model rendering longer is killed "
                                   "and fails; 0: no limit")
    threads: int = Field(default=0, ge=0, description="0: let the executor decide")
    models_per_worker: int = Field(default=50, ge=1, description="worker replaced after this many")
    worker_memory_mb: int = Field(default=6000, ge=256, description="worker replaced above this RSS")


class LightingConfig(_Section):
    hdri_probability: float = Field(default=0.8, ge=0, le=1, description="when HDRIs are available")
    hdri_strength: tuple[float, float] = _range(0.6, 1.6)
    sun_strength: tuple[float, float] = _range(1.0, 4.0)
    sun_elevation_deg: tuple[float, float] = _range(15.0, 75.0)
    extra_lights: tuple[int, int] = _range(0, 2)
    color_temperature_k: tuple[float, float] = _range(3500.0, 7500.0)
    environment_tint: tuple[float, float] = Field(default=(0.0, 0.3), description="[min, max] blend of a "
                                           "colour-temperature tint into the HDRI or sky")
    sky_type: Literal["SINGLE_SCATTERING", "MULTIPLE_SCATTERING", "PREETHAM", "HOSEK_WILKIE"] = Field(
        default="MULTIPLE_SCATTERING", description="Blender sky texture model (no HDRI)")
    sky_strength: tuple[float, float] = _range(0.3, 0.8)
    sun_size_deg: tuple[float, float] = _range(0.5, 4.0)
    sun_light_probability: float = Field(default=0.4, ge=0, le=1,
                                         description="an extra light is a sun, else an area light")
    area_light_power_w: tuple[float, float] = _range(100.0, 600.0)
    area_light_size: tuple[float, float] = Field(default=(0.3, 2.0), description="[min, max] side, m")
    light_distance: tuple[float, float] = Field(default=(2.0, 5.0), description="[min, max] from the "
                                                "object's centre, m")


class MaterialConfig(_Section):
    metallic_probability: float = Field(default=0.5, ge=0, le=1)
    roughness: tuple[float, float] = _range(0.15, 0.8)
    clearcoat_probability: float = Field(default=0.2, ge=0, le=1)
    texture_probability: float = Field(default=0.6, ge=0, le=1)
    texture_kinds: list[Literal["noise", "scratches", "brushed", "image"]] = Field(
        default_factory=lambda: ["noise", "scratches", "brushed", "image"],
        description="kinds a textured material draws from (image: only when textures are cached)")
    texture_scale: tuple[float, float] = Field(default=(2.0, 12.0), description="[min, max] "
                                               "procedural feature frequency, per m")
    bump_strength: tuple[float, float] = _range(0.0, 0.3)
    anisotropic: tuple[float, float] = Field(default=(0.5, 0.9), description="[min, max] of brushed metal")


class GroundConfig(_Section):
    enabled: bool = True
    size: float = Field(default=40.0, gt=0, description="side of the ground plane, m")
    texture_probability: float = Field(default=0.7, ge=0, le=1)
    image_probability: float = Field(default=0.5, ge=0, le=1, description="a textured ground uses a "
                                     "cached image texture (when there is one), else a procedural one")
    tile_size: tuple[float, float] = Field(default=(0.3, 2.0), description="[min, max] texture period, m")
    roughness: tuple[float, float] = _range(0.3, 1.0)


class AssetsConfig(_Section):
    cache_dir: str | None = Field(default=None, description="downloaded HDRIs and textures")
    split: Literal["train", "val", "test"] = "train"
    required: list[str] = Field(default_factory=list, description="asset names that must be present")
    val_fraction: float = Field(default=0.1, ge=0, le=1, description="share of assets held out for val "
                                "(by a stable hash of the asset name)")
    test_fraction: float = Field(default=0.1, ge=0, le=1, description="share held out for test")

    @model_validator(mode="after")
    def _fractions(self):
        if self.val_fraction + self.test_fraction > 1:
            raise ValueError("assets.val_fraction + assets.test_fraction must be at most 1")
        return self


class MaskConfig(_Section):
    width_px: float = Field(default=2.0, gt=0, description="line width of curve masks, pixels")
    curves: Literal["sharp", "non_seam", "all"] = "sharp"
    min_visible_px: float = Field(default=10.0, ge=0, description="drop a curve from a view below this "
                                  "many pixels (corner stubs of hidden curves measured at 2-8 px; a curve "
                                  "visible over 3.5 px of length has about 10)")
    depth_tolerance_m: float = Field(
        default=1e-3, ge=0, description="visibility: absolute depth slack, m (twice the default mesh "
        "deflection of a 1 m object, so a point on the exact surface is not hidden by its facets)")
    depth_tolerance_px: float = Field(
        default=1.0, ge=0, description="visibility: depth slack of z * this / f (pixel footprints), "
        "for concave creases, where the rendered depth near the curve is nearer than the curve")
    qa_depth_jump: float = Field(default=0.02, gt=0, description="label QA: a depth discontinuity is a "
                                 "jump between neighbouring pixels above this fraction of the depth")
    qa_crease_deg: float = Field(default=20.0, gt=0, lt=180, description="label QA: a crease is a turn of "
                                 "the back-projected pixel polyline above this, degrees (above the "
                                 "mesh's angular deflection)")
    qa_min_discontinuity_share: float = Field(default=0.95, ge=0, le=1, description="label QA fails below "
                                              "this share of mask pixels near a depth/normal discontinuity")
    qa_max_undrawn_share: float = Field(default=0.02, ge=0, le=1, description="label QA fails above this "
                                        "share of visible sharp-curve length without mask pixels")
    qa_max_reprojection_px: float = Field(default=1.25, gt=0, description="label QA fails above this median "
                                          "distance of lifted mask pixels to their curve, in pixel footprints "
                                          "(z / f); about 0.42 * width_px by construction")
    qa_reference_views: int = Field(default=3, ge=0, description="label QA: views per model checked against "
                                    "exact ray casts of curve points on the mesh (evenly spaced; 0 = none)")
    qa_max_hidden_drawn_share: float = Field(default=0.02, ge=0, le=1, description="label QA fails above this "
                                             "share of the reference's visible length drawn where curves are "
                                             "hidden (measured 0.4-1.1 % on rendered parts at 128-256 px)")
    qa_max_visible_undrawn_share: float = Field(default=0.02, ge=0, le=1, description="label QA fails above "
                                                "this share of the reference's visible length left undrawn "
                                                "(measured 1.4 % on the demo split at 128 px: silhouettes whose "
                                                "own faces are thinner than a pixel)")


class ShardConfig(_Section):
    models_per_shard: int = Field(default=8, ge=1)


class Recipe(_Section):
    name: str
    seed: int = 0
    source: SourceConfig = SourceConfig()
    cad: CadConfig = CadConfig()
    views: ViewsConfig = ViewsConfig()
    cameras: CameraConfig = CameraConfig()
    render: RenderConfig = RenderConfig()
    lighting: LightingConfig = LightingConfig()
    materials: MaterialConfig = MaterialConfig()
    ground: GroundConfig = GroundConfig()
    assets: AssetsConfig = AssetsConfig()
    masks: MaskConfig = MaskConfig()
    shards: ShardConfig = ShardConfig()

    def canonical_json(self) -> str:
        return json.dumps(self.model_dump(mode="json"), sort_keys=True, separators=(",", ":"))

    @property
    def hash(self) -> str:
        """sha256 of the canonical JSON of the validated recipe (defaults filled in)."""
        return hashlib.sha256(self.canonical_json().encode()).hexdigest()

    def with_overrides(self, **sections) -> Recipe:
        """A copy with some fields of some sections replaced: ``with_overrides(views={"count": 4})``."""
        data = self.model_dump()
        for key, value in sections.items():
            if isinstance(value, dict):
                data[key] = {**data[key], **value}
            else:
                data[key] = value
        return parse_recipe(data, where="overrides")


def _format_validation(e: ValidationError, where: str) -> str:
    lines = []
    for err in e.errors():
        key = ".".join(str(p) for p in err["loc"]) or "(top level)"
        msg = err["msg"]
        if err["type"] == "extra_forbidden":
            msg = "unknown key"
        lines.append(f"  {key}: {msg}")
    return f"{where}: invalid recipe\n" + "\n".join(lines)


def parse_recipe(data, where: str = "recipe") -> Recipe:
    if not isinstance(data, dict):
        raise RecipeError(f"{where}: a recipe must be a YAML mapping, got {type(data).__name__}")
    try:
        return Recipe.model_validate(data)
    except ValidationError as e:
        raise RecipeError(_format_validation(e, where)) from None


def load_recipe(path) -> Recipe:
    """Read and validate a recipe YAML file, or raise ``RecipeError`` naming the bad key."""
    path = Path(path)
    try:
        data = yaml.load(path.read_text(), Loader=yaml.CSafeLoader)
    except FileNotFoundError:
        raise RecipeError(f"{path}: recipe file not found") from None
    except yaml.YAMLError as e:
        raise RecipeError(f"{path}: not valid YAML ({e})") from None
    return parse_recipe(data, where=str(path))


def model_seed(recipe_seed: int, model_id: str) -> int:
    """A 64-bit seed from (recipe seed, model id) alone, stable across machines and Python runs."""
    h = hashlib.sha256(f"{int(recipe_seed)}:{model_id}".encode()).digest()
    return int.from_bytes(h[:8], "little")


def model_rng(recipe_seed: int, model_id: str, stream: str = "") -> np.random.Generator:
    """The generator for one model (and optionally one named stream of it, e.g. "cameras")."""
    seed = model_seed(recipe_seed, f"{model_id}/{stream}" if stream else model_id)
    return np.random.default_rng(seed)
