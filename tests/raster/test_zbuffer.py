"""The z-buffer against analytic depth: planes (fronto-parallel, tilted, crossing the camera plane),
a box, and bad input."""

import numpy as np
import pytest
import trimesh

from wireframe100k import cameras
from wireframe100k.errors import MaskError
from wireframe100k.raster.zbuffer import rasterize

W, H = 64, 48


def _plane_depth(n, d, K, w2c, W, H):
    """Analytic camera z of the world plane n . X = d at every pixel centre (inf where missed)."""
    R, t = w2c[:3, :3], w2c[:3, 3]
    nc = R @ n  # plane in camera frame: nc . Xc = d + nc . t
    dc = d + nc @ t
    ys, xs = np.mgrid[0:H, 0:W]
    rays = np.stack([xs, ys, np.ones_like(xs)], -1).reshape(-1, 3) @ np.linalg.inv(K).T
    with np.errstate(divide="ignore"):
        z = dc / (rays @ nc)
    return z.reshape(H, W)


def _quad(corners):
    return np.asarray(corners, float), np.array([[0, 1, 2], [0, 2, 3]])


def test_fronto_parallel_plane_exact_depth_everywhere():
    K = cameras.intrinsics(W, H, 50.0)
    w2c = np.eye(4)
    V, F = _quad([[-10, -10, 2.5], [10, -10, 2.5], [10, 10, 2.5], [-10, 10, 2.5]])
    depth, fid = rasterize(V, F, K, w2c, W, H)
    assert depth.shape == (H, W) and depth.dtype == np.float32 and fid.dtype == np.int32
    assert np.all(depth == np.float32(2.5))
    assert set(np.unique(fid)) == {0, 1}


def test_tilted_plane_is_perspective_correct():
    K = cameras.intrinsics(W, H, 40.0)
    w2c = cameras.look_at([0.3, -2.0, 1.2], [0, 0, 0])
    # A big square in the plane z = 0.2 x + 0.1 y: far from a fronto-parallel plane, so affine
    # interpolation of z (instead of 1/z) would be off by centimetres.
    s = 5.0
    V = np.array([[x, y, 0.2 * x + 0.1 * y] for x, y in [(-s, -s), (s, -s), (s, s), (-s, s)]])
    depth, fid = rasterize(V, np.array([[0, 1, 2], [0, 2, 3]]), K, w2c, W, H)
    n = np.array([-0.2, -0.1, 1.0])
    want = _plane_depth(n, 0.0, K, w2c, W, H)
    hit = depth > 0
    assert hit.sum() > 0.5 * W * H
    assert np.all(np.isfinite(want[hit])) and np.all(want[hit] > 0)
    assert np.abs(depth[hit] - want[hit]).max() < 1e-5 * want[hit].max()
    # Misses are exactly the pixels whose ray leaves the square (or points away from the plane).
    X = cameras.pixels_to_world(np.stack(np.meshgrid(np.arange(W), np.arange(H)), -1).reshape(-1, 2),
                                np.where(np.isfinite(want) & (want > 0), want, 1.0).ravel(), K, w2c)
    inside = (np.abs(X[:, 0]) <= s) & (np.abs(X[:, 1]) <= s) & (np.isfinite(want) & (want > 0)).ravel()
    assert np.array_equal(hit.ravel(), inside)
    assert np.all(fid[~hit] == -1) and np.all(fid[hit] >= 0)


def test_ground_plane_crossing_the_camera_plane_is_clipped_not_dropped():
    K = cameras.intrinsics(W, H, 30.0)
    # Camera 1 m above a 40 m ground, looking horizontally: the ground extends behind the camera.
    w2c = cameras.look_at([0, 0, 1.0], [0, 5.0, 1.0])
    V, F = _quad([[-20, -20, 0], [20, -20, 0], [20, 20, 0], [-20, 20, 0]])
    depth, fid = rasterize(V, F, K, w2c, W, H)
    want = _plane_depth(np.array([0, 0, 1.0]), 0.0, K, w2c, W, H)
    ys = np.arange(H)
    below = ys > (H - 1) / 2  # rows below the horizon see the ground
    for y in ys:
        row = depth[y]
        if below[y]:
            # within the 20 m half-size: exact; the horizon rows reach past it
            ok = want[y] < 19.0
            assert np.all(row[ok] > 0)
            np.testing.assert_allclose(row[ok], want[y][ok], rtol=1e-5)
        else:
            assert np.all(row == 0)
    # The whole plane behind the camera: nothing, no crash.
    back = cameras.look_at([0, 0, 1.0], [0, -5.0, 3.0])
    V2, F2 = _quad([[-1, 1, 0], [1, 1, 0], [1, 2, 0], [-1, 2, 0]])
    d2, f2 = rasterize(V2, F2, K, back, W, H)
    assert np.all(d2 == 0) and np.all(f2 == -1)


def test_box_front_face_depth_and_face_ids():
    box = trimesh.creation.box(extents=[1.0, 1.0, 1.0])  # centred at the origin
    K = cameras.intrinsics(W, H, 40.0)
    w2c = cameras.look_at([0, -3.0, 0], [0, 0, 0])  # looks along +y at the y = -0.5 face
    depth, fid = rasterize(box.vertices, box.faces, K, w2c, W, H)
    # The face covers |x|, |z| <= 0.5 at z_cam = 2.5: pixels with |u - cx| <= 0.5 * 40 / 2.5 = 8.
    cx, cy = (W - 1) / 2, (H - 1) / 2
    xs, ys = np.meshgrid(np.arange(W), np.arange(H))
    inside = (np.abs(xs - cx) <= 8) & (np.abs(ys - cy) <= 8)
    assert np.array_equal(depth > 0, inside)
    assert inside.sum() == 16 * 16
    assert np.all(np.abs(depth[inside] - 2.5) < 1e-6)
    front = np.nonzero(np.all(np.isclose(box.vertices[box.faces][:, :, 1], -0.5), axis=1))[0]
    assert set(np.unique(fid[inside])) <= set(front.tolist())
    # Turned 30 degrees about z: two faces visible, depth matches each face's plane.
    w2c = cameras.look_at([3.0 * np.sin(0.5), -3.0 * np.cos(0.5), 0.0], [0, 0, 0])
    depth, fid = rasterize(box.vertices, box.faces, K, w2c, W, H)
    hit = depth > 0
    normals = box.face_normals[fid[hit]]
    seen = {tuple(np.round(n).astype(int)) for n in normals}
    assert seen == {(0, -1, 0), (1, 0, 0)}
    for n in seen:
        n = np.array(n, float)
        want = _plane_depth(n, 0.5, K, w2c, W, H)
        sel = hit & np.all(np.isclose(box.face_normals[np.maximum(fid, 0)], n), axis=-1)
        assert np.abs(depth[sel] - want[sel]).max() < 1e-5


def test_nearest_surface_wins_regardless_of_face_order():
    K = cameras.intrinsics(W, H, 50.0)
    near = _quad([[-1, -1, 2.0], [1, -1, 2.0], [1, 1, 2.0], [-1, 1, 2.0]])[0]
    far = near + [0, 0, 1.0]
    F = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]])
    for V in (np.concatenate([near, far]), np.concatenate([far, near])):
        depth, fid = rasterize(V, F, K, np.eye(4), W, H)
        assert np.all(depth[depth > 0] == 2.0)
        assert (depth > 0).sum() == 50 * 48  # x in [6.5, 56.5] -> columns 7..56; all 48 rows


def test_coincident_faces_tie_to_the_lower_face_id():
    K = cameras.intrinsics(W, H, 50.0)
    V, F = _quad([[-1, -1, 2.0], [1, -1, 2.0], [1, 1, 2.0], [-1, 1, 2.0]])
    F2 = np.concatenate([F[::-1], F])  # faces 0, 1 and 2, 3 cover the same pixels at the same z
    depth, fid = rasterize(V, F2, K, np.eye(4), W, H)
    assert set(np.unique(fid[depth > 0])) == {0, 1}


def test_empty_and_bad_input():
    K = cameras.intrinsics(W, H, 50.0)
    d, f = rasterize(np.zeros((0, 3)), np.zeros((0, 3), int), K, np.eye(4), W, H)
    assert d.shape == (H, W) and np.all(d == 0) and np.all(f == -1)
    V, F = _quad([[0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]])
    with pytest.raises(MaskError, match="face indices"):
        rasterize(V, F + 2, K, np.eye(4), W, H)
    with pytest.raises(MaskError, match="vertices"):
        rasterize(V[:, :2], F, K, np.eye(4), W, H)
    with pytest.raises(MaskError, match="3x3"):
        rasterize(V, F, np.eye(4), np.eye(4), W, H)
    # A triangle degenerate to a line draws nothing and does not divide by zero.
    d, f = rasterize(np.array([[0, 0, 1.0], [0.1, 0, 1.0], [0.2, 0, 1.0]]), np.array([[0, 1, 2]]),
                     K, np.eye(4), W, H)
    assert np.all(d == 0)
