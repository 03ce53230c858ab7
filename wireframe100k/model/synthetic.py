"""Synthetic training samples in the exact ``Wireframe100K`` sample format (CONTRACTS.md), for the
model's tests and benchmark: a few random 3D curves (lines, circles, Beziers) seen by V cameras on
a ring, drawn with OpenCV into the instance masks and, darker, into smooth random images.

Depth is a plane behind the curves (the camera distance) with the curve pixels at their projected
camera z. Not the renderer: cheap, but the masks are real projections, consistent across views.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import torch
from scipy.spatial import cKDTree

from ..cameras import focal_from_fov, intrinsics, look_at, project
from ..curves import CURVE_CLASS_IDS, BezierChain, Ellipse, Line


def random_curves(rng: np.random.Generator, n_curves: int) -> list:
    """``n_curves`` curves cycling through line, ellipse (a circle), bezier; ids random, distinct."""
    ids = np.sort(rng.choice(1000, n_curves, replace=False))
    out = []
    for k, cid in enumerate(ids):
        kind = ("line", "ellipse", "bezier")[k % 3]
        c = rng.uniform([-0.3, -0.3, 0.1], [0.3, 0.3, 0.5])
        if kind == "line":
            d = rng.normal(size=3)
            d *= rng.uniform(0.25, 0.4) / np.linalg.norm(d)
            out.append(Line(id=int(cid), p0=c - d, p1=c + d))
        elif kind == "ellipse":
            n = rng.normal(size=3)
            n /= np.linalg.norm(n)
            m = np.cross(n, rng.normal(size=3))
            r = rng.uniform(0.12, 0.22)
            out.append(Ellipse(id=int(cid), center=c, normal=n, major=m / np.linalg.norm(m), a=r, b=r))
        else:
            ctrl = c + rng.uniform(-0.3, 0.3, (4, 3))
            out.append(BezierChain(id=int(cid), segments=ctrl[None]))
    return out


def _arc_points(curve, n: int) -> np.ndarray:
    """n points (n, 3) uniform by arc length."""
    t = np.linspace(*curve.domain(), 20 * n)
    p = curve.points(t)
    s = np.concatenate([[0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    u = np.linspace(0, s[-1], n)
    return np.stack([np.interp(u, s, p[:, i]) for i in range(3)], 1)


def synthetic_sample(rng: np.random.Generator, n_views: int = 4, size: int = 64, n_curves: int = 3,
                     width_px: int = 2, points: int = 32) -> dict:
    """One sample dict with the keys and dtypes of ``wireframe100k.data.Wireframe100K`` (batch it
    with ``wireframe100k.data.collate``)."""
    H = W = size
    curves = random_curves(rng, n_curves)
    Q = len(curves)
    images = np.zeros((n_views, 3, H, W), np.float32)
    depth = np.zeros((n_views, 1, H, W), np.float32)
    masks = np.zeros((n_views, Q, H, W), bool)
    Ks, w2cs = [], []
    K = intrinsics(W, H, focal_from_fov(math.radians(40), W))
    dense = [c.points(np.linspace(*c.domain(), 400)) for c in curves]
    for v in range(n_views):
        az = 2 * math.pi * v / n_views + rng.uniform(-0.2, 0.2)
        el = math.radians(rng.uniform(25, 50))
        eye = 2.0 * np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
        w2c = look_at(eye, [0.0, 0.0, 0.3])
        Ks.append(K)
        w2cs.append(w2c)
        back = cv2.resize(rng.uniform(0.3, 0.9, (4, 4, 3)).astype(np.float32), (W, H), interpolation=cv2.INTER_CUBIC)
        img = np.clip(back + rng.normal(0, 0.02, (H, W, 3)), 0, 1).astype(np.float32)
        z_map = np.full((H, W), np.linalg.norm(eye) + 0.5, np.float32)
        for q, p in enumerate(dense):
            uv, z = project(p, K, w2c)
            ok = np.isfinite(uv).all(1)
            m = np.zeros((H, W), np.uint8)
            cv2.polylines(m, [np.round(uv[ok] * 4).astype(np.int32)], False, 1, width_px, cv2.LINE_8, shift=2)
            masks[v, q] = m > 0
            yy, xx = np.nonzero(m)
            _, nn = cKDTree(uv[ok]).query(np.stack([xx, yy], 1))
            z_map[yy, xx] = np.minimum(z_map[yy, xx], z[ok][nn])
        img[masks[v].any(0)] *= 0.15
        images[v] = img.transpose(2, 0, 1)
        depth[v, 0] = z_map
    return {
        "model_id": f"synth-{int(rng.integers(1 << 30)):09d}",
        "view_ids": torch.arange(n_views, dtype=torch.int64),
        "images": torch.from_numpy(images),
        "depth": torch.from_numpy(depth),
        "fg": torch.from_numpy(masks.any(1, keepdims=True).astype(np.float32)),
        "K": torch.tensor(np.stack(Ks), dtype=torch.float32),
        "w2c": torch.tensor(np.stack(w2cs), dtype=torch.float32),
        "curve_ids": torch.tensor([c.id for c in curves], dtype=torch.int64),
        "curve_types": torch.tensor([CURVE_CLASS_IDS[c.type] for c in curves], dtype=torch.int64),
        "curve_masks": torch.from_numpy(masks),
        "curve_pixels": torch.from_numpy(np.argwhere(masks).astype(np.int64)),  # rows (v, q, y, x)
        "curve_points": torch.tensor(np.stack([_arc_points(c, points) for c in curves]), dtype=torch.float32),
    }
