"""The ground: a large square plane at z = 0 under the object, plain or textured.

JSON-able dict (colours linear Rec.709 RGB, lengths in metres, angles in degrees)::

    {"enabled": bool, "size", "roughness", "color": [r, g, b], "rotation_deg",
     "texture": null | {"kind": "image", "image": {...}, "tile_size"} |
                {"kind": "checker" | "tiles" | "noise" | "voronoi", "color2", "tile_size"}}

The texture is laid out in world XY, ``tile_size`` metres per period, rotated by ``rotation_deg``.
"""

from __future__ import annotations

import numpy as np

from .draws import random_color
from .draws import uniform as _u

PROCEDURAL_KINDS = ("checker", "tiles", "noise", "voronoi")


def sample_ground(cfg, textures, rng: np.random.Generator) -> dict:
    """A ground per ``cfg`` (a ``recipe.GroundConfig``); ``textures``: the split's texture assets."""
    if not cfg.enabled:
        return {"enabled": False}
    ground = {"enabled": True, "size": float(cfg.size), "roughness": _u(rng, cfg.roughness),
              "color": random_color(rng, (0.0, 0.6), (0.15, 0.85)),
              "rotation_deg": _u(rng, (0.0, 360.0)), "texture": None}
    if rng.random() < cfg.texture_probability:
        tile = _u(rng, cfg.tile_size)
        if textures and rng.random() < cfg.image_probability:
            tex = textures[int(rng.integers(len(textures)))]
            ground["texture"] = {"kind": "image", "image": tex.to_dict(), "tile_size": tile}
        else:
            kind = PROCEDURAL_KINDS[int(rng.integers(len(PROCEDURAL_KINDS)))]
            ground["texture"] = {"kind": kind, "color2": random_color(rng, (0.0, 0.6), (0.15, 0.85)),
                                 "tile_size": tile}
    return ground
