"""Pinhole cameras in the OpenCV convention (docs/format.md section 1), plain numpy.

- ``K`` is 3x3 in pixels; pixel centres are at integer coordinates, so the centre of a W x H
  image is ((W - 1) / 2, (H - 1) / 2) and the image spans [-0.5, W - 0.5] x [-0.5, H - 0.5].
- ``w2c`` is 4x4 with x_cam = R x_world + t; the camera looks along +z, x right, y down.
- The OpenGL / NeRF / Blender convention (looks along -z, y up) appears only in conversions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# OpenCV camera axes expressed in OpenGL camera axes (flip y and z); its own inverse.
_CV_FROM_GL = np.diag([1.0, -1.0, -1.0, 1.0])


def intrinsics(width: int, height: int, fx: float, fy: float | None = None,
               cx: float | None = None, cy: float | None = None) -> np.ndarray:
    """3x3 K; the principal point defaults to the image centre ((W-1)/2, (H-1)/2)."""
    fy = fx if fy is None else fy
    cx = (width - 1) / 2.0 if cx is None else cx
    cy = (height - 1) / 2.0 if cy is None else cy
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])


def focal_from_fov(fov: float, size: int) -> float:
    """Focal length in pixels for a full field of view ``fov`` (radians) across ``size`` pixels."""
    return size / (2.0 * math.tan(fov / 2.0))


def fov_from_focal(focal: float, size: int) -> float:
    """Full field of view in radians across ``size`` pixels for a focal length in pixels."""
    return 2.0 * math.atan(size / (2.0 * focal))


def look_at(eye, target, up=(0.0, 0.0, 1.0), roll: float = 0.0) -> np.ndarray:
    """w2c (4x4, OpenCV) of a camera at ``eye`` looking at ``target``, world ``up`` pointing
    up in the image, then rolled by ``roll`` radians about the viewing axis (clockwise in the image).
    """
    eye, target, up = (np.asarray(v, dtype=np.float64) for v in (eye, target, up))
    z = target - eye
    n = np.linalg.norm(z)
    if n == 0:
        raise ValueError("look_at: eye and target coincide")
    z = z / n
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:  # looking straight along up: any horizontal x will do
        x = np.cross(z, np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0]))
    x = x / np.linalg.norm(x)
    y = np.cross(z, x)
    c, s = math.cos(roll), math.sin(roll)
    x, y = c * x + s * y, -s * x + c * y
    R = np.stack([x, y, z])
    w2c = np.eye(4)
    w2c[:3, :3] = R
    w2c[:3, 3] = -R @ eye
    return w2c


def camera_center(w2c) -> np.ndarray:
    """Camera position in the world, shape (3,)."""
    w2c = np.asarray(w2c, dtype=np.float64)
    return -w2c[:3, :3].T @ w2c[:3, 3]


def to_camera(points, w2c) -> np.ndarray:
    """World points (N, 3) to camera-frame points (N, 3)."""
    w2c = np.asarray(w2c, dtype=np.float64)
    return np.asarray(points, dtype=np.float64) @ w2c[:3, :3].T + w2c[:3, 3]


def project(points, K, w2c) -> tuple[np.ndarray, np.ndarray]:
    """Project world points (N, 3): pixel coordinates (N, 2) as (x, y), and camera z (N,).

    Points with z <= 0 (at or behind the camera) get NaN pixel coordinates.
    """
    pc = to_camera(points, w2c)
    z = pc[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = (pc @ np.asarray(K, dtype=np.float64).T)[:, :2] / z[:, None]
    uv[z <= 0] = np.nan
    return uv, z


def backproject(depth, K, w2c, mask=None) -> np.ndarray:
    """World points of the pixels of a z-depth map (H, W) where depth > 0 (and ``mask``), (N, 3).

    Points come in row-major pixel order.
    """
    depth = np.asarray(depth, dtype=np.float64)
    sel = depth > 0 if mask is None else (depth > 0) & mask
    y, x = np.nonzero(sel)
    return pixels_to_world(np.stack([x, y], axis=1), depth[y, x], K, w2c)


def pixels_to_world(xy, z, K, w2c) -> np.ndarray:
    """World points of pixels ``xy`` (N, 2) at camera depths ``z`` (N,), shape (N, 3)."""
    xy = np.asarray(xy, dtype=np.float64)
    z = np.asarray(z, dtype=np.float64)
    Kinv = np.linalg.inv(np.asarray(K, dtype=np.float64))
    rays = np.concatenate([xy, np.ones((len(xy), 1))], axis=1) @ Kinv.T
    pc = rays * z[:, None]
    w2c = np.asarray(w2c, dtype=np.float64)
    return (pc - w2c[:3, 3]) @ w2c[:3, :3]


def w2c_to_c2w_opengl(w2c) -> np.ndarray:
    """OpenCV w2c -> camera-to-world in the OpenGL / NeRF / Blender convention."""
    return np.linalg.inv(np.asarray(w2c, dtype=np.float64)) @ _CV_FROM_GL


def c2w_opengl_to_w2c(c2w) -> np.ndarray:
    """Camera-to-world in the OpenGL / NeRF / Blender convention -> OpenCV w2c."""
    return _CV_FROM_GL @ np.linalg.inv(np.asarray(c2w, dtype=np.float64))


@dataclass(frozen=True)
class Camera:
    """One view's camera: ``K`` (3, 3), ``w2c`` (4, 4), image ``width`` x ``height`` pixels."""

    K: np.ndarray
    w2c: np.ndarray
    width: int
    height: int

    def project(self, points):
        return project(points, self.K, self.w2c)

    @property
    def center(self) -> np.ndarray:
        return camera_center(self.w2c)

    def to_dict(self) -> dict:
        return {"K": np.asarray(self.K, dtype=np.float64).tolist(),
                "w2c": np.asarray(self.w2c, dtype=np.float64).tolist(),
                "width": int(self.width), "height": int(self.height)}

    @classmethod
    def from_dict(cls, d: dict) -> Camera:
        K, w2c = np.asarray(d["K"], dtype=np.float64), np.asarray(d["w2c"], dtype=np.float64)
        if K.shape != (3, 3) or w2c.shape != (4, 4):
            raise ValueError(f"camera: K must be 3x3 and w2c 4x4, got {K.shape} and {w2c.shape}")
        return cls(K=K, w2c=w2c, width=int(d["width"]), height=int(d["height"]))
