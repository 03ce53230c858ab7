"""A numpy z-buffer: camera-z depth and face ids of a triangle mesh, one sample per pixel centre.

Same sampling as the renderer's one-sample depth pass (docs/format.md section 1): pixel (x, y) is the
point (x, y) of the OpenCV image plane (pixel centres at integer coordinates), its depth is the camera
z of the nearest surface on the ray through it, 0 where no triangle covers it.

How: triangles are clipped against the near plane z = ``near`` in camera space (so a triangle that
crosses the camera plane is cut, not dropped, and nothing divides by z <= 0), projected, and every
(triangle, pixel centre in its bounding box) pair is tested at once in numpy, in chunks of
``_CHUNK_PAIRS`` pairs. 1/z is affine in screen space for a planar triangle, so interpolating it with
screen barycentrics gives the exact perspective-correct z. Ties go to the lower face index.
"""

from __future__ import annotations

import numpy as np

from ..errors import MaskError

# (triangle, pixel) pairs tested per numpy pass: bounds memory at ~100 bytes a pair.
_CHUNK_PAIRS = 1 << 21
# Barycentric slack so that a pixel centre exactly on an edge shared by two triangles is not lost
# to rounding in both (a crack); far below a pixel for any sane triangle.
_BARY_EPS = 1e-9
_NO_FACE = np.iinfo(np.int64).max


def _clip_near(pc: np.ndarray, fid: np.ndarray, near: float) -> tuple[np.ndarray, np.ndarray]:
    """Clip camera-space triangles (T, 3, 3) against z >= near: triangles (T', 3, 3) and face ids.

    A triangle with one vertex in front keeps a smaller triangle; with two in front it becomes a
    quad, split into two triangles; with none in front it is dropped.
    """
    front = pc[:, :, 2] >= near
    nfront = front.sum(axis=1)
    out_t, out_f = [pc[nfront == 3]], [fid[nfront == 3]]

    def cut(a, b):  # point on segment a-b (T, 3) where z == near
        s = ((near - a[:, 2]) / (b[:, 2] - a[:, 2]))[:, None]
        return a + s * (b - a)

    for k in (1, 2):
        sel = np.nonzero(nfront == k)[0]
        if len(sel) == 0:
            continue
        t, f = pc[sel], front[sel]
        # Rotate vertex order (keeping the winding) so the odd vertex out comes first.
        odd = f if k == 1 else ~f
        first = np.argmax(odd, axis=1)
        idx = (first[:, None] + np.arange(3)[None]) % 3
        t = np.take_along_axis(t, idx[:, :, None], axis=1)
        v0, v1, v2 = t[:, 0], t[:, 1], t[:, 2]
        c01, c02 = cut(v0, v1), cut(v0, v2)
        if k == 1:  # v0 in front, v1 and v2 behind
            out_t.append(np.stack([v0, c01, c02], axis=1))
            out_f.append(fid[sel])
        else:  # v0 behind, v1 and v2 in front: quad c01, v1, v2, c02
            out_t.append(np.stack([c01, v1, v2], axis=1))
            out_t.append(np.stack([c01, v2, c02], axis=1))
            out_f += [fid[sel], fid[sel]]
    return np.concatenate(out_t), np.concatenate(out_f)


def rasterize(vertices, faces, K, w2c, width: int, height: int, near: float = 1e-3):
    """Depth and face ids of a triangle mesh seen by an OpenCV pinhole camera.

    vertices (V, 3) world, metres; faces (F, 3) vertex indices; K (3, 3) pixels; w2c (4, 4);
    ``near`` (m): geometry closer to the camera plane is clipped away.
    Returns ``depth`` (H, W) float32, camera z in metres, 0 where no triangle covers the pixel
    centre, and ``face_id`` (H, W) int32, the index into ``faces`` of the visible triangle, -1 = none.
    Back faces are not culled (the renderer draws both sides).
    """
    V = np.asarray(vertices, dtype=np.float64)
    Fc = np.asarray(faces)
    K = np.asarray(K, dtype=np.float64)
    w2c = np.asarray(w2c, dtype=np.float64)
    W, H = int(width), int(height)
    if V.ndim != 2 or V.shape[1] != 3:
        raise MaskError(f"rasterize: vertices must be (V, 3), got {V.shape}")
    if Fc.ndim != 2 or Fc.shape[1] != 3 or (Fc.size and not np.issubdtype(Fc.dtype, np.integer)):
        raise MaskError(f"rasterize: faces must be (F, 3) integers, got {Fc.shape} {Fc.dtype}")
    if Fc.size and (Fc.min() < 0 or Fc.max() >= len(V)):
        raise MaskError(f"rasterize: face indices outside [0, {len(V)})")
    if K.shape != (3, 3) or w2c.shape != (4, 4):
        raise MaskError(f"rasterize: K must be 3x3 and w2c 4x4, got {K.shape} and {w2c.shape}")
    if W <= 0 or H <= 0:
        raise MaskError(f"rasterize: image size must be positive, got {W}x{H}")
    if not near > 0:
        raise MaskError(f"rasterize: near must be positive, got {near}")

    zbuf = np.full(H * W, np.inf)
    fbuf = np.full(H * W, _NO_FACE, dtype=np.int64)
    if Fc.size:
        pc = (V @ w2c[:3, :3].T + w2c[:3, 3])[Fc]  # (F, 3, 3) camera space
        tri, fid = _clip_near(pc, np.arange(len(Fc)), near)
        _raster(tri, fid, K, W, H, zbuf, fbuf)
    hit = np.isfinite(zbuf)
    depth = np.where(hit, zbuf, 0.0).astype(np.float32).reshape(H, W)
    return depth, np.where(hit, fbuf, -1).astype(np.int32).reshape(H, W)


def _raster(tri, fid, K, W, H, zbuf, fbuf) -> None:
    """Fill the flat buffers ``zbuf`` (camera z, inf = empty) and ``fbuf`` with triangles (T, 3, 3)."""
    z = tri[:, :, 2]
    uvw = tri @ K.T
    x, y = uvw[:, :, 0] / z, uvw[:, :, 1] / z
    # Pixel centres inside each triangle's screen bounding box, clipped to the image.
    x0 = np.maximum(np.ceil(x.min(axis=1)), 0)
    x1 = np.minimum(np.floor(x.max(axis=1)), W - 1)
    y0 = np.maximum(np.ceil(y.min(axis=1)), 0)
    y1 = np.minimum(np.floor(y.max(axis=1)), H - 1)
    # Barycentrics are affine in (x, y): b1 = (A1 (x - x_0) + B1 (y - y_0)) / D, same for b2.
    ex1, ey1 = x[:, 1] - x[:, 0], y[:, 1] - y[:, 0]
    ex2, ey2 = x[:, 2] - x[:, 0], y[:, 2] - y[:, 0]
    D = ex1 * ey2 - ex2 * ey1
    keep = (x1 >= x0) & (y1 >= y0) & (np.abs(D) > 1e-12)
    idx = np.nonzero(keep)[0]
    if len(idx) == 0:
        return
    x0, x1, y0, y1 = (a[idx].astype(np.int64) for a in (x0, x1, y0, y1))
    D = D[idx]
    # b1 = (ey2 dx - ex2 dy) / D, b2 = (-ey1 dx + ex1 dy) / D with dx = x - x_0, dy = y - y_0.
    c1x, c1y = ey2[idx] / D, -ex2[idx] / D
    c2x, c2y = -ey1[idx] / D, ex1[idx] / D
    ox, oy = x[idx, 0], y[idx, 0]
    iz = 1.0 / z[idx]  # (T, 3) 1/z at the vertices, interpolated by (b0, b1, b2)
    fid = fid[idx]
    bw = x1 - x0 + 1
    n = bw * (y1 - y0 + 1)

    # Chunks of whole triangles with at most _CHUNK_PAIRS pairs (a huge triangle gets its own).
    csum = np.cumsum(n)
    starts = [0]
    while starts[-1] < len(n):
        base = csum[starts[-1] - 1] if starts[-1] else 0
        nxt = int(np.searchsorted(csum, base + _CHUNK_PAIRS, side="right"))
        starts.append(max(nxt, starts[-1] + 1))
    for a, b in zip(starts[:-1], starts[1:]):
        cnt = n[a:b]
        t = np.repeat(np.arange(a, b), cnt)
        local = np.arange(int(cnt.sum())) - np.repeat(np.cumsum(cnt) - cnt, cnt)
        px = x0[t] + local % bw[t]
        py = y0[t] + local // bw[t]
        dx, dy = px - ox[t], py - oy[t]
        b1 = c1x[t] * dx + c1y[t] * dy
        b2 = c2x[t] * dx + c2y[t] * dy
        b0 = 1.0 - b1 - b2
        inside = (b0 >= -_BARY_EPS) & (b1 >= -_BARY_EPS) & (b2 >= -_BARY_EPS)
        t, b0, b1, b2 = t[inside], b0[inside], b1[inside], b2[inside]
        pix = (py * W + px)[inside]
        zz = 1.0 / (b0 * iz[t, 0] + b1 * iz[t, 1] + b2 * iz[t, 2])
        # Nearest per pixel by scatter-min, then the lowest face id among the pairs at that depth.
        before = zbuf[pix]
        np.minimum.at(zbuf, pix, zz)
        after = zbuf[pix]
        fbuf[pix[after < before]] = _NO_FACE  # a nearer surface replaces the face seen so far
        win = zz == after
        np.minimum.at(fbuf, pix[win], fid[t[win]])
