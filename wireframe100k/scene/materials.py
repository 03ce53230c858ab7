"""The object's material: a principled BSDF with random base colour, metallic, roughness and clear
coat, optionally textured so that texture edges that are not geometry appear, as in real photos.

JSON-able dict (colours linear Rec.709 RGB; scales in features per metre; angles in degrees)::

    {"base_color": [r, g, b], "metallic": 0|1, "roughness", "coat_weight", "coat_roughness",
     "texture": null | {"kind": "noise" | "scratches" | "brushed" | "image", ...}}

Textures, all in object coordinates (the mesh has no UVs; object = world frame, metres):
- ``noise``: fractal noise blends the base colour with a second colour and varies roughness;
- ``scratches``: thin random lines (edges of a stretched Voronoi pattern) of another colour and
  roughness;
- ``brushed``: noise stretched along one direction (``stretch`` times), modulating roughness and
  colour slightly, with anisotropic reflection along the brushing direction;
- ``image``: a cached texture (colour and optional roughness map) box-projected at
  ``scale`` tiles per metre, tinted towards the base colour by ``tint``.
Every kind adds a bump of ``bump_strength`` from its own pattern.
"""

from __future__ import annotations

import numpy as np

from .draws import random_color
from .draws import uniform as _u


def _rotation(rng) -> list[float]:
    return [round(float(x), 6) for x in rng.uniform(0.0, 360.0, 3)]


def _texture(kind: str, cfg, rng, textures, base, metallic: bool) -> dict:
    if kind == "image":
        tex = textures[int(rng.integers(len(textures)))]
        return {"kind": "image", "image": tex.to_dict(), "scale": _u(rng, (0.5, 4.0)),
                "rotation_deg": _rotation(rng), "tint": _u(rng, (0.0, 0.6)),
                "bump_strength": _u(rng, cfg.bump_strength)}
    out = {"kind": kind, "scale": _u(rng, cfg.texture_scale), "rotation_deg": _rotation(rng),
           "bump_strength": _u(rng, cfg.bump_strength)}
    if kind == "noise":
        f = rng.uniform(0.3, 0.8)  # the second colour is a darker or lighter version of the first
        second = [min(1.0, c * f) if rng.random() < 0.6 else min(1.0, c / f) for c in base]
        out.update(color2=[round(float(c), 6) for c in second], detail=_u(rng, (1.0, 8.0)),
                   distortion=_u(rng, (0.0, 1.5)), contrast=_u(rng, (0.2, 1.0)),
                   roughness_variation=_u(rng, (0.05, 0.4)))
    elif kind == "scratches":
        out.update(color2=random_color(rng, (0.0, 0.2), (0.6, 1.0) if metallic else (0.1, 0.9)),
                   stretch=_u(rng, (8.0, 60.0)), width=_u(rng, (0.01, 0.05)),
                   density=_u(rng, (0.3, 1.0)), roughness_variation=_u(rng, (-0.3, 0.3)))
    elif kind == "brushed":
        out.update(stretch=_u(rng, (40.0, 300.0)), anisotropic=_u(rng, cfg.anisotropic),
                   roughness_variation=_u(rng, (0.05, 0.25)), color_variation=_u(rng, (0.0, 0.15)))
    else:
        raise ValueError(f"unknown texture kind {kind!r}")
    return out


def sample_material(cfg, textures, rng: np.random.Generator) -> dict:
    """A material per ``cfg`` (a ``recipe.MaterialConfig``); ``textures``: the split's texture
    ``Asset``s (may be empty: ``image`` is then left out of the kinds drawn from)."""
    metallic = bool(rng.random() < cfg.metallic_probability)
    if metallic:  # metals: mostly greys, some warm or cool tints (steel, brass, copper, anodised)
        base = random_color(rng, (0.0, 0.35), (0.55, 0.95))
    else:
        base = random_color(rng, (0.0, 0.9), (0.08, 0.95))
    mat = {"base_color": base, "metallic": int(metallic), "roughness": _u(rng, cfg.roughness),
           "coat_weight": 0.0, "coat_roughness": 0.0, "texture": None}
    if rng.random() < cfg.clearcoat_probability:
        mat["coat_weight"], mat["coat_roughness"] = _u(rng, (0.3, 1.0)), _u(rng, (0.0, 0.3))
    kinds = [k for k in cfg.texture_kinds if k != "image" or textures]
    if kinds and rng.random() < cfg.texture_probability:
        mat["texture"] = _texture(kinds[int(rng.integers(len(kinds)))], cfg, rng, textures, base, metallic)
    return mat
