"""Synthetic parts with exact curves, for the fitting tests and benchmark (numpy / trimesh).

Not a renderer: a part is a few axis-aligned boxes on a ground plane, with curves that are exactly
on its surface (the box edges, plus circles, arcs and Bezier curves drawn on planar faces). Depth
and face ids come from the z-buffer (``raster.zbuffer.rasterize``), instance masks from the mask
stage (``raster.masks.curve_masks``, occlusion-aware), so a fit of these views sees what it would
see in a real build, minus the renderer's anti-aliasing.

- ``simple``: a 1.0 x 0.6 x 0.4 m box (12 edges), a circle on top, a semicircle on a side face and
  an S-shaped Bezier on the front face: 15 curves.
- ``stepped``: the same box with a second box on top (12 more edges, four of them concave creases)
  and two more circles and a Bezier: 30 curves.
"""

from __future__ import annotations

import math

import numpy as np
import trimesh

from ..cameras import Camera, focal_from_fov, intrinsics, look_at
from ..curves import BezierChain, CurvesDocument, Ellipse
from ..raster.scenes import box_curves, box_mesh
from ..recipe import MaskConfig

PARTS = ("simple", "stepped")


def part(name: str = "simple") -> tuple[CurvesDocument, trimesh.Trimesh]:
    """Curves (world frame) and mesh of a synthetic part (module docstring)."""
    if name not in PARTS:
        raise ValueError(f"part must be one of {PARTS}, got {name!r}")
    lo, hi = np.array([-0.5, -0.3, 0.0]), np.array([0.5, 0.3, 0.4])
    meshes = [box_mesh(lo, hi)]
    curves: list = box_curves(lo, hi, 0)
    curves.append(Ellipse(id=20, center=[-0.25, 0.05, 0.4], normal=[0, 0, 1.0], major=[1.0, 0, 0], a=0.15, b=0.15))
    curves.append(Ellipse(id=21, center=[0.5, 0.0, 0.12], normal=[1.0, 0, 0], major=[0, 1.0, 0],
                          a=0.16, b=0.16, t0=0.0, t1=math.pi))
    curves.append(BezierChain(id=22, segments=[[[-0.42, -0.3, 0.08], [-0.2, -0.3, 0.45],
                                                [-0.05, -0.3, -0.1], [0.25, -0.3, 0.3]]]))
    if name == "stepped":
        lo2, hi2 = np.array([0.05, -0.2, 0.4]), np.array([0.45, 0.2, 0.6])
        meshes.append(box_mesh(lo2, hi2))
        curves += box_curves(lo2, hi2, 30)
        curves.append(Ellipse(id=50, center=[0.25, 0.0, 0.6], normal=[0, 0, 1.0], major=[1.0, 0, 0], a=0.1, b=0.1))
        curves.append(Ellipse(id=51, center=[-0.5, 0.0, 0.2], normal=[-1.0, 0, 0], major=[0, 1.0, 0], a=0.1, b=0.1))
        curves.append(BezierChain(id=52, segments=[[[0.1, 0.3, 0.05], [0.2, 0.3, 0.35],
                                                    [0.35, 0.3, 0.0], [0.45, 0.3, 0.3]]]))
    return CurvesDocument(model_id=f"synthetic-{name}", curves=curves,
                          source={"kind": "synthetic", "part": name}), trimesh.util.concatenate(meshes)


def cameras_around(n: int, rng: np.random.Generator, target, width: int = 512, height: int = 512,
                   distance=(2.0, 3.0), elevation_deg=(25.0, 65.0), fov_deg: float = 40.0) -> list[Camera]:
    """``n`` cameras looking at ``target`` from stratified azimuths, random elevations and distances."""
    K = intrinsics(width, height, focal_from_fov(math.radians(fov_deg), width))
    out = []
    for i in range(n):
        az = 2 * math.pi * (i + rng.uniform(0.2, 0.8)) / n
        el = math.radians(rng.uniform(*elevation_deg))
        r = rng.uniform(*distance)
        direction = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
        eye = np.asarray(target) + r * direction
        out.append(Camera(K=K, w2c=look_at(eye, target), width=width, height=height))
    return out


def synthetic_model(name: str = "simple", n_views: int = 12, rng: np.random.Generator | None = None,
                    width: int = 512, height: int = 512, masks: MaskConfig | None = None):
    """A ``data.ModelData`` of a synthetic part: per view depth (object and ground), fg, camera and
    occlusion-aware curve pixels; rgb is left black (fitting does not read it)."""
    from ..data import ModelData, ViewData
    from ..raster.masks import curve_masks, prepare_curves
    from ..raster.zbuffer import rasterize

    rng = np.random.default_rng(0) if rng is None else rng
    doc, mesh = part(name)
    n_obj = len(mesh.faces)
    ground = trimesh.Trimesh([[-20, -20, 0], [20, -20, 0], [20, 20, 0], [-20, 20, 0]], [[0, 1, 2], [0, 2, 3]],
                             process=False)
    scene = trimesh.util.concatenate([mesh, ground])
    target = mesh.bounds.mean(axis=0)
    prepared = prepare_curves(doc)
    views = []
    for i, cam in enumerate(cameras_around(n_views, rng, target, width, height)):
        depth, face = rasterize(scene.vertices, scene.faces, cam.K, cam.w2c, width, height)
        vm = curve_masks(prepared, cam, depth, masks)
        views.append(ViewData(index=i, rgb=np.zeros((height, width, 3), np.uint8), depth=depth,
                              fg=(face >= 0) & (face < n_obj), camera=cam, yx=vm.yx, ids=vm.ids,
                              visible=vm.visible))
    return ModelData(model_id=doc.model_id, curves=doc, scene={"synthetic": name}, views=views)


def drop_pixels(model, fraction: float, rng: np.random.Generator):
    """A copy of ``model`` with ``fraction`` of every view's curve pixels deleted at random."""
    from dataclasses import replace

    views = []
    for v in model.views:
        keep = rng.random(len(v.ids)) >= fraction
        views.append(replace(v, yx=v.yx[keep], ids=v.ids[keep]))
    return replace(model, views=views)


def swap_ids(model, fraction: float, rng: np.random.Generator):
    """A copy of ``model`` where ``fraction`` of the (instance, view) occurrences carry a wrong id:
    random pairs of instances seen in the same view exchange their ids in that view."""
    from dataclasses import replace

    present = [np.unique(v.ids) for v in model.views]
    n_swaps = int(round(fraction * sum(len(p) for p in present) / 2))
    ids = [v.ids.copy() for v in model.views]
    done: set[tuple[int, int]] = set()
    while n_swaps > 0:
        vi = int(rng.integers(len(ids)))
        free = [int(c) for c in present[vi] if (vi, int(c)) not in done]
        if len(free) < 2:
            continue
        a, b = rng.choice(free, size=2, replace=False)
        orig = model.views[vi].ids
        ids[vi][orig == a], ids[vi][orig == b] = b, a
        done |= {(vi, int(a)), (vi, int(b))}
        n_swaps -= 1
    return replace(model, views=[replace(v, ids=i) for v, i in zip(model.views, ids)])
