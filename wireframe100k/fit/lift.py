"""Lifting: the pixels of each curve instance, in every view, to world points through the depth map.

For one view with depth (H, W) camera z (0 = no hit), camera K / w2c and instance pixels ``yx``:

1. *Off the surface*: a pixel with depth 0 (or, with ``use_fg``, off the object mask) is not
   lifted; it stays a 2D target. By default ground pixels are lifted: beside a curve on the ground
   (a part's bottom edges) they are as close to the curve as the part's own pixels, and lifting
   only one side of the mask band would bias the lifts by half its width.
2. *Behind an edge* (depth discontinuity): a mask pixel next to an occluding edge may see the
   farther surface behind it. A pixel is kept only if its depth is within ``depth_jump_px``
   footprints (+ ``depth_jump_m``) of the nearest depth in a (2r+1)^2 window around it.
3. *Grazing*: on a surface seen nearly edge-on one pixel spans a long stretch of surface, so a
   pixel of the mask band lifts far from the curve. A pixel is kept only if its depth changes by
   at most ``max_slope`` footprints per pixel step (63 deg from frontal at the default 2),
   measured on its own side of any edge (the smaller of the forward and backward differences).
   Grazing lifts are used only for an instance too sparsely seen to be fitted without them.
4. *Far from the instance's other lifts*, judged in the other views' images (multi-view
   consistency): each lift is projected into every other view that has pixels of the same
   instance; where the depth test says it is visible there (``raster.masks.VisibilityTest``,
   ``visibility_tolerance_px``), it votes *for* if it lands within ``consistency_px`` pixels of the
   instance's pixels and *against* otherwise; hidden there, it abstains. A lift is kept when the
   votes for outnumber those against, or when there is none against (a stretch of curve that no
   other view sees cannot be checked, so it is trusted). Testing in the images rather than by 3D distance to the
   other views' lifts also rejects lifts that several views agree on wrongly: a curve on a face
   seen edge-on by two cameras in the face's plane lifts, in both, onto the same wrong edge.
   A view whose share of kept lifts of an instance is below ``min_view_keep`` is dropped for that
   instance altogether, 2D targets included: its instance id is most likely another curve's.

The kept lifts of an instance are averaged on a voxel grid (``voxel_px`` footprints), so every
stretch of curve weighs the same whatever the number of views that saw it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.ndimage import minimum_filter
from scipy.spatial import cKDTree

from ..cameras import pixels_to_world
from ..errors import WireframeError
from ..recipe import MaskConfig
from .settings import FitSettings


@dataclass
class ViewInput:
    """What fitting needs of one view: ``depth`` (H, W) float camera z (0 = no hit), ``fg`` (H, W)
    bool, ``camera`` (``cameras.Camera``), instance pixels ``yx`` (N, 2) rows/columns and ``ids`` (N,)."""

    index: int
    depth: np.ndarray
    fg: np.ndarray
    camera: object
    yx: np.ndarray
    ids: np.ndarray


@dataclass
class Instance:
    """One curve instance after lifting.

    ``points`` (N, 3) kept lifts (world, m) with ``point_views`` (N,) their view positions;
    ``voxels`` (M, 3) their voxel means; ``pixels`` {view position: (K, 2) float (x, y) mask pixels}
    of the views kept for this instance (the 2D targets).
    """

    id: int
    points: np.ndarray
    point_views: np.ndarray
    voxels: np.ndarray
    pixels: dict[int, np.ndarray] = field(default_factory=dict)


@dataclass
class Lifted:
    """All instances of a model, the pixel footprint ``unit`` (m) and rejection counts ``stats``."""

    instances: dict[int, Instance]
    unit: float
    stats: dict[str, int]


def _slope(depth: np.ndarray, valid: np.ndarray, y: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Depth change per pixel step (N,) at pixels (y, x), metres: in each image direction the
    smaller of the forward and backward difference over valid neighbours (so that a pixel beside
    an edge is judged on its own face), combined as a gradient norm."""
    H, W = depth.shape
    d = np.where(valid, depth, np.nan)
    z = d[y, x]
    g = []
    for dy, dx in ((0, 1), (1, 0)):
        fwd = np.abs(d[np.clip(y + dy, 0, H - 1), np.clip(x + dx, 0, W - 1)] - z)
        bwd = np.abs(z - d[np.clip(y - dy, 0, H - 1), np.clip(x - dx, 0, W - 1)])
        with np.errstate(invalid="ignore"):
            gi = np.fmin(fwd, bwd)
        g.append(np.nan_to_num(gi, nan=0.0))
    return np.hypot(*g)


def _lift_view(view: ViewInput, s: FitSettings):
    """(points (N, 3), ids (N,), footprint z/f (N,), grazing flags (N,)) of one view's pixels that
    are on a surface and not behind an edge, and the counts of the others."""
    depth = np.asarray(view.depth, dtype=np.float64)
    H, W = depth.shape
    yx = np.asarray(view.yx).astype(np.int64).reshape(-1, 2)
    ids = np.asarray(view.ids).astype(np.int64).reshape(-1)
    if len(yx) and (yx.min() < 0 or yx[:, 0].max() >= H or yx[:, 1].max() >= W):
        raise WireframeError(f"view {view.index}: curve pixel outside the {W}x{H} image", stage="fit")
    valid = depth > 0
    if s.use_fg:
        valid &= np.asarray(view.fg, dtype=bool)
    near = minimum_filter(np.where(valid, depth, np.inf), size=2 * s.depth_window_px + 1, mode="nearest")
    K = np.asarray(view.camera.K, dtype=np.float64)
    f = float(np.sqrt(K[0, 0] * K[1, 1]))
    y, x = yx[:, 0], yx[:, 1]
    z = depth[y, x]
    on = valid[y, x]
    front = on & (z <= near[y, x] + s.depth_jump_m + s.depth_jump_px * z / f)
    grazing = _slope(depth, valid, y[front], x[front]) > s.max_slope * z[front] / f
    pts = pixels_to_world(np.stack([x, y], axis=1)[front], z[front], K, view.camera.w2c)
    counts = {"pixels": len(yx), "off_surface": int((~on).sum()), "behind_edge": int((on & ~front).sum())}
    return pts, ids[front], z[front] / f, grazing, counts


def _voxel_means(p: np.ndarray, size: float) -> np.ndarray:
    """Means (M, 3) of the points (N, 3) in each occupied cube of side ``size``."""
    if not len(p):
        return np.zeros((0, 3))
    keys = np.floor(p / size).astype(np.int64)
    _, inv = np.unique(keys, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    n = np.bincount(inv)
    return np.stack([np.bincount(inv, weights=p[:, j]) / n for j in range(3)], axis=1)


def lift_views(views: list[ViewInput], settings: FitSettings = FitSettings()) -> Lifted:
    """Lift every instance of every view (module docstring). Raises ``WireframeError`` (stage fit)
    when no curve pixel lands on a surface in any view."""
    from ..raster.masks import VisibilityTest

    s = settings
    stats = {"pixels": 0, "off_surface": 0, "behind_edge": 0, "grazing": 0, "inconsistent": 0,
             "view_dropped": 0}
    lifted, footprints = [], []
    for v in views:
        pts, ids, fp, graze, counts = _lift_view(v, s)
        for k, n in counts.items():
            stats[k] += n
        lifted.append((pts, ids, graze))
        footprints.append(fp)
    fp = np.concatenate(footprints) if footprints else np.zeros(0)
    if len(fp) == 0:
        raise WireframeError("no curve pixel of any view lands on a surface (all depth 0 or off fg)",
                             stage="fit")
    unit = float(np.median(fp))

    vis_cfg = MaskConfig(depth_tolerance_m=s.depth_jump_m, depth_tolerance_px=s.visibility_tolerance_px)
    tests = [VisibilityTest(v.camera, v.depth, vis_cfg) for v in views]
    pixels: list[dict[int, np.ndarray]] = []          # per view: {instance id: (K, 2) x, y}
    for v in views:
        ids = np.asarray(v.ids).astype(np.int64).reshape(-1)
        xy = np.asarray(v.yx).reshape(-1, 2)[:, ::-1].astype(np.float64)
        order = np.argsort(ids, kind="stable")
        uniq, first = np.unique(ids[order], return_index=True)
        pixels.append(dict(zip(uniq.tolist(), np.split(xy[order], first[1:]))))

    instances: dict[int, Instance] = {}
    for cid in sorted(set().union(*[set(p) for p in pixels])):
        trees = {wi: cKDTree(px[cid]) for wi, px in enumerate(pixels) if cid in px}
        kept, pts_out, views_out, graze_out = set(), [], [], []
        lifted_views = set()
        for vi, (pts, ids, graze) in enumerate(lifted):
            p, g = pts[ids == cid], graze[ids == cid]
            if not len(p):
                continue
            lifted_views.add(vi)
            votes_for = np.zeros(len(p), dtype=np.int64)
            votes_against = np.zeros(len(p), dtype=np.int64)
            for wi, tree in trees.items():
                if wi == vi:
                    continue
                uv, z, inside = tests[wi].project(p)
                seen = tests[wi].visible(uv, z, inside)
                if seen.any():
                    near = tree.query(uv[seen], distance_upper_bound=s.consistency_px)[0] <= s.consistency_px
                    votes_for[seen] += near
                    votes_against[seen] += ~near
            ok = (votes_for > votes_against) | (votes_against == 0)
            stats["inconsistent"] += int((~ok).sum())
            if ok.mean() < s.min_view_keep:
                stats["view_dropped"] += 1
                continue
            kept.add(vi)
            pts_out.append(p[ok])
            views_out.append(np.full(int(ok.sum()), vi))
            graze_out.append(g[ok])
        # 2D targets: the views kept above, and views where no pixel could be lifted at all.
        targets = {wi: px[cid] for wi, px in enumerate(pixels)
                   if cid in px and (wi in kept or wi not in lifted_views)}
        pts = np.concatenate(pts_out) if pts_out else np.zeros((0, 3))
        pv = np.concatenate(views_out) if views_out else np.zeros(0, np.int64)
        graze = np.concatenate(graze_out) if graze_out else np.zeros(0, bool)
        # Grazing lifts only when the instance has too few others to be fitted at all.
        if len(_voxel_means(pts[~graze], s.voxel_px * unit)) >= s.min_points:
            stats["grazing"] += int(graze.sum())
            pts, pv = pts[~graze], pv[~graze]
        instances[cid] = Instance(id=cid, points=pts, point_views=pv,
                                  voxels=_voxel_means(pts, s.voxel_px * unit), pixels=targets)
    return Lifted(instances=instances, unit=unit, stats=stats)
