"""Framing: how far a camera must stand for the whole object to be in view, and whether it is.

Lengths in metres, angles in degrees, pixel coordinates with pixel centres at integers (the image
spans [-0.5, W - 0.5] x [-0.5, H - 0.5]; docs/format.md section 1).
"""

from __future__ import annotations

import math

import numpy as np

from ..cameras import project


def bounding_radius(bbox) -> float:
    """Radius of the sphere around the bbox ((2, 3) [min, max]) centre through its corners, m."""
    b = np.asarray(bbox, dtype=np.float64).reshape(2, 3)
    return 0.5 * float(np.linalg.norm(b[1] - b[0]))


def fit_distance(radius: float, fov_deg: float, width: int, height: int, margin: float) -> float:
    """The distance from a sphere's centre at which a camera looking at it (horizontal FOV
    ``fov_deg``, centred principal point) sees the sphere fill all but ``margin`` of the image's
    half-size along its shorter side. The sphere's image is then a disc inside the image whatever
    the roll, so everything within the sphere is in view."""
    tan_half = math.tan(math.radians(fov_deg) / 2.0) * min(width, height) / width
    return radius / math.sin(math.atan((1.0 - margin) * tan_half))


def bbox_corners(bbox) -> np.ndarray:
    """The 8 corners (8, 3) of a bbox (2, 3)."""
    b = np.asarray(bbox, dtype=np.float64).reshape(2, 3)
    return np.array([[b[i, 0], b[j, 1], b[k, 2]] for i in (0, 1) for j in (0, 1) for k in (0, 1)])


def in_frame(view: dict, bbox) -> bool:
    """True when every bbox corner projects in front of the camera and inside the image of ``view``
    (a dict with ``K``, ``w2c``, ``width``, ``height``)."""
    uv, z = project(bbox_corners(bbox), view["K"], view["w2c"])
    W, H = int(view["width"]), int(view["height"])
    return bool(np.all(z > 0) and np.all((uv[:, 0] >= -0.5) & (uv[:, 0] <= W - 0.5)
                                         & (uv[:, 1] >= -0.5) & (uv[:, 1] <= H - 0.5)))


def border_share(fg: np.ndarray) -> float:
    """Share of the image's border pixels (the outermost ring) that are foreground, in [0, 1]:
    0 when the object touches no image edge. ``fg``: (H, W) bool."""
    fg = np.asarray(fg, dtype=bool)
    ring = np.concatenate([fg[0], fg[-1], fg[1:-1, 0], fg[1:-1, -1]])
    return round(float(ring.mean()), 6)
