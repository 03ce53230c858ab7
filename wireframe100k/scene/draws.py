"""Small random draws shared by the scene samplers: rounded uniform values, and random HSV colours
as linear Rec.709 RGB (Blender's scene-linear working space), so what ``scene.json`` records is
what the shader gets."""

from __future__ import annotations

import colorsys

import numpy as np


def srgb_to_linear(c):
    """sRGB-encoded values in [0, 1] to linear (the IEC 61966-2-1 curve)."""
    c = np.asarray(c, dtype=np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def random_color(rng: np.random.Generator, saturation=(0.0, 1.0), value=(0.0, 1.0),
                 hue=(0.0, 1.0)) -> list[float]:
    """A linear RGB colour (3 floats) from hue, saturation and sRGB value uniform in their ranges."""
    h, s, v = rng.uniform(*hue), rng.uniform(*saturation), rng.uniform(*value)
    rgb = srgb_to_linear(colorsys.hsv_to_rgb(h % 1.0, s, v))
    return [round(float(x), 6) for x in rgb]


def uniform(rng: np.random.Generator, lo_hi, nd: int = 6) -> float:
    """A float uniform in [lo, hi), rounded to ``nd`` decimals (stable JSON across machines)."""
    return round(float(rng.uniform(*lo_hi)), nd)
