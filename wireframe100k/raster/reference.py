"""An independent reference for label QA: exact visibility of curve points by ray casting against
the model's triangle mesh (``mesh.ply``), and the label errors of a view's masks against it.

Nothing here uses the mask code's sampling or visibility test, the rendered depth or the face ids:
each curve is sampled ``spacing_px`` apart in the image (from its own arc-length parametrisation),
and a sample is visible when the segment from the camera centre to it crosses no triangle more
than ``slack_m`` before it (Moller-Trumbore in world space, float64). The slack keeps a point of
the exact B-rep curve from being hidden by the facets of its own surfaces (chords lie up to the
mesh deflection in front of a curved surface); it is the recipe's ``depth_tolerance_m``.

Speed: triangles are binned by the ``_TILE`` x ``_TILE`` pixel tiles their projection covers, and
each sample is tested against the triangles of its tile whose nearest vertex is nearer than it
only (exact: a triangle that hides a point covers the point's image position and lies in front of
it). Triangles reaching behind the camera plane are tested against every sample.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

from ..cameras import Camera

_TILE = 8  # pixels
_NEAR = 1e-6  # m: triangles with a vertex nearer the camera plane go to every tile
_CHUNK = 1 << 20  # (sample, triangle) pairs per numpy pass


class RayCaster:
    """Exact visibility of world points from one camera against a triangle mesh (``vertices``
    (V, 3) m, ``faces`` (F, 3)), with the triangles binned once by image tile."""

    def __init__(self, camera: Camera, vertices: np.ndarray, faces: np.ndarray):
        V = np.asarray(vertices, dtype=np.float64)
        F = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
        self.w2c = np.asarray(camera.w2c, dtype=np.float64)
        self.K = np.asarray(camera.K, dtype=np.float64)
        self.eye = -self.w2c[:3, :3].T @ self.w2c[:3, 3]
        self.nx = math.ceil(int(camera.width) / _TILE) + 2  # one ring of tiles off the image
        self.ny = math.ceil(int(camera.height) / _TILE) + 2
        T = V[F]  # (F, 3, 3)
        self.v0, self.e1, self.e2 = T[:, 0], T[:, 1] - T[:, 0], T[:, 2] - T[:, 0]
        tuv, tz = self._project(T)
        self.zmin = tz.min(axis=1)  # a triangle can hide only points behind its nearest vertex
        behind = (tz <= _NEAR).any(axis=1)
        x0, y0 = self._tiles(tuv.min(axis=1))
        x1, y1 = self._tiles(tuv.max(axis=1))
        x0, y0 = np.where(behind, 0, x0), np.where(behind, 0, y0)
        x1, y1 = np.where(behind, self.nx - 1, x1), np.where(behind, self.ny - 1, y1)
        # (triangle, tile) pairs, sorted by tile
        w, h = x1 - x0 + 1, y1 - y0 + 1
        n = w * h
        tri = np.repeat(np.arange(len(F)), n)
        local = np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n)
        tile = (y0[tri] + local // w[tri]) * self.nx + (x0[tri] + local % w[tri])
        order = np.argsort(tile, kind="stable")
        self.tri, tile = tri[order], tile[order]
        self.start = np.searchsorted(tile, np.arange(self.nx * self.ny))
        self.count = np.searchsorted(tile, np.arange(self.nx * self.ny), side="right") - self.start

    def _project(self, X):
        c = X @ self.w2c[:3, :3].T + self.w2c[:3, 3]
        z = c[..., 2]
        zs = np.where(z > _NEAR, z, 1.0)
        K = self.K
        uv = np.stack([(K[0, 0] * c[..., 0] + K[0, 1] * c[..., 1]) / zs + K[0, 2],
                       K[1, 1] * c[..., 1] / zs + K[1, 2]], axis=-1)
        return uv, z

    def _tiles(self, uv):
        tx = np.clip(np.floor(uv[..., 0] / _TILE).astype(np.int64) + 1, 0, self.nx - 1)
        ty = np.clip(np.floor(uv[..., 1] / _TILE).astype(np.int64) + 1, 0, self.ny - 1)
        return tx, ty

    def visible(self, points: np.ndarray, slack_m: float) -> np.ndarray:
        """(N,) bool: the segment from the camera centre to each world point (N, 3) crosses no
        triangle more than ``slack_m`` before it."""
        P = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        vis = np.ones(len(P), dtype=bool)
        if len(P) == 0 or len(self.v0) == 0:
            return vis
        puv, pz = self._project(P)
        px, py = self._tiles(puv)
        ptile = py * self.nx + px
        pc = self.count[ptile]
        step = max(1, _CHUNK // max(1, int(pc.max())))
        for a in range(0, len(P), step):
            cnt = pc[a:a + step]
            owner = np.repeat(np.arange(a, a + len(cnt)), cnt)
            if len(owner) == 0:
                continue
            rank = np.arange(len(owner)) - np.repeat(np.cumsum(cnt) - cnt, cnt)
            t_idx = self.tri[self.start[ptile[owner]] + rank]
            keep = self.zmin[t_idx] < pz[owner]
            owner, t_idx = owner[keep], t_idx[keep]
            d = P[owner] - self.eye  # the point is at ray parameter 1
            length = np.linalg.norm(d, axis=1)
            e1, e2 = self.e1[t_idx], self.e2[t_idx]
            pv = np.cross(d, e2)
            det = np.einsum("ij,ij->i", e1, pv)
            ok = np.abs(det) > 1e-18
            inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
            tv = self.eye - self.v0[t_idx]
            u = np.einsum("ij,ij->i", tv, pv) * inv
            qv = np.cross(tv, e1)
            v = np.einsum("ij,ij->i", d, qv) * inv
            t = np.einsum("ij,ij->i", e2, qv) * inv
            hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0) & (t < 1 - slack_m / np.maximum(length, 1e-12))
            vis[np.unique(owner[hit])] = False
        return vis


def curve_samples(curve, camera: Camera, spacing_px: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(points (N, 3), uv (N, 2), in-image flags (N,)) of ``curve``, sampled so that consecutive
    samples in front of the camera are about ``spacing_px`` apart in the image (from the curve's
    nearest camera depth on a coarse pass)."""
    f = float(max(camera.K[0][0], camera.K[1][1]))
    coarse = curve.points(np.linspace(*curve.domain(), 65))
    w2c = np.asarray(camera.w2c, dtype=np.float64)
    z = coarse @ w2c[2, :3] + w2c[2, 3]
    pts = curve.sample(spacing_px * max(0.05, float(z.min())) / f / 1.5)
    uv, zz = camera.project(pts)
    inside = (zz > 0) & np.isfinite(uv).all(axis=1) & (uv[:, 0] >= -0.5) & (uv[:, 0] <= camera.width - 0.5) \
        & (uv[:, 1] >= -0.5) & (uv[:, 1] <= camera.height - 0.5)
    return pts, uv, inside


def view_label_errors(curves, camera: Camera, caster: RayCaster, yx, ids, width_px: float, slack_m: float,
                      min_length_px: float = 0.0, spacing_px: float = 0.5) -> dict:
    """Label errors of one view's masks (``yx`` (N, 2), ``ids`` (N,)) against the reference
    (``caster``: a ``RayCaster`` of this camera and the model's mesh), for ``curves`` (those masks
    are drawn for), in image pixels of curve length:

    - ``visible_px``: visible length of the curves, counting only curves visible over at least
      ``min_length_px`` (shorter ones the masks stage may drop by ``min_visible_px``);
    - ``undrawn_px``: of it, the length with no mask pixel of its curve within width / 2 + 1 px;
    - ``hidden_drawn_px``: mask pixels farther than width / 2 + 1 px from every visible sample of
      their curve, divided by ``width_px`` (a band's pixels per pixel of length): drawn where the
      curve is hidden. (The 1 px forgives where a visible piece ends.)
    """
    yx = np.asarray(yx).astype(np.int64).reshape(-1, 2)
    ids = np.asarray(ids).astype(np.int64).reshape(-1)
    reach = width_px / 2 + 1.0
    out = {"visible_px": 0.0, "undrawn_px": 0.0, "hidden_drawn_px": 0.0}
    by_id = {c.id: c for c in curves}
    for cid in sorted(set(by_id) | set(np.unique(ids).tolist())):
        drawn = yx[ids == cid][:, ::-1].astype(np.float64)
        c = by_id.get(cid)
        if c is None:  # a mask of no known curve: all of it is wrong
            out["hidden_drawn_px"] += len(drawn) / width_px
            continue
        pts, uv, inside = curve_samples(c, camera, spacing_px)
        vis = inside.copy()
        vis[inside] = caster.visible(pts[inside], slack_m)
        seg = vis[1:] & vis[:-1]
        step = np.linalg.norm(np.diff(uv, axis=0), axis=1)
        length = float(step[seg].sum())
        if len(drawn):
            d = cKDTree(uv[vis]).query(drawn)[0] if vis.any() else np.full(len(drawn), np.inf)
            out["hidden_drawn_px"] += float((d > reach).sum()) / width_px
        if length < max(min_length_px, 1e-9):
            continue
        mid = 0.5 * (uv[1:] + uv[:-1])[seg]
        d = cKDTree(drawn).query(mid)[0] if len(drawn) else np.full(len(mid), np.inf)
        out["visible_px"] += length
        out["undrawn_px"] += float(step[seg][d > reach].sum())
    return out
