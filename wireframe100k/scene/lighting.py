"""Lighting of a model's scene: an HDRI environment when the split has HDRIs (with probability
``hdri_probability``), else Blender's sky texture with a random sun plus 0-N random area or sun
lights. Every light has a colour temperature, so lighting colour varies from warm to cool.

The result is a JSON-able dict (angles in degrees, distances in metres, power in watts):

- ``{"kind": "hdri", "hdri": {"name", "files"}, "strength", "rotation_deg", "tint":
  {"temperature_k", "amount"}, "lights": []}``
- ``{"kind": "sky", "sky": {"type", "strength", "sun_elevation_deg", "sun_rotation_deg",
  "sun_size_deg", "air_density", "aerosol_density", "ozone_density"}, "tint": {...},
  "lights": [{"type": "area", "location", "target", "size", "power_w", "temperature_k"} |
  {"type": "sun", "elevation_deg", "azimuth_deg", "strength", "angle_deg", "temperature_k"}]}``

A light's azimuth is measured in the world XY plane from +X towards +Y, and a sun light at (elevation,
azimuth) shines from that direction; the sky's ``sun_rotation_deg`` is Blender's own sun rotation.
"""

from __future__ import annotations

import math

import numpy as np

from .draws import uniform as _u


def _tint(cfg, rng, amount) -> dict:
    return {"temperature_k": _u(rng, cfg.color_temperature_k, 3), "amount": _u(rng, amount)}


def _extra_light(cfg, rng, target) -> dict:
    temp = _u(rng, cfg.color_temperature_k, 3)
    if rng.random() < cfg.sun_light_probability:
        return {"type": "sun", "elevation_deg": _u(rng, cfg.sun_elevation_deg),
                "azimuth_deg": _u(rng, (0.0, 360.0)), "strength": _u(rng, cfg.sun_strength),
                "angle_deg": _u(rng, (0.5, 10.0)), "temperature_k": temp}
    d, el, az = _u(rng, cfg.light_distance), math.radians(rng.uniform(20.0, 80.0)), rng.uniform(0, 2 * math.pi)
    loc = np.asarray(target) + d * np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az),
                                            math.sin(el)])
    return {"type": "area", "location": [round(float(x), 6) for x in loc],
            "target": [round(float(x), 6) for x in target], "size": _u(rng, cfg.area_light_size),
            "power_w": _u(rng, cfg.area_light_power_w, 3), "temperature_k": temp}


def sample_lighting(cfg, hdris, rng: np.random.Generator, target) -> dict:
    """Lighting per ``cfg`` (a ``recipe.LightingConfig``); ``hdris``: the split's HDRI ``Asset``s
    (may be empty); ``target``: the object's centre (3,), where area lights point."""
    if hdris and rng.random() < cfg.hdri_probability:
        hdri = hdris[int(rng.integers(len(hdris)))]
        return {"kind": "hdri", "hdri": hdri.to_dict(), "strength": _u(rng, cfg.hdri_strength),
                "rotation_deg": _u(rng, (0.0, 360.0)), "tint": _tint(cfg, rng, cfg.environment_tint),
                "lights": []}
    sky = {"type": cfg.sky_type, "strength": _u(rng, cfg.sky_strength),
           "sun_elevation_deg": _u(rng, cfg.sun_elevation_deg), "sun_rotation_deg": _u(rng, (0.0, 360.0)),
           "sun_size_deg": _u(rng, cfg.sun_size_deg), "air_density": _u(rng, (0.5, 2.0)),
           "aerosol_density": _u(rng, (0.0, 3.0)), "ozone_density": _u(rng, (0.5, 2.0))}
    n = int(rng.integers(cfg.extra_lights[0], cfg.extra_lights[1] + 1))
    return {"kind": "sky", "sky": sky, "tint": _tint(cfg, rng, cfg.environment_tint),
            "lights": [_extra_light(cfg, rng, target) for _ in range(n)]}
