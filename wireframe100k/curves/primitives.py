"""Parametric curve primitives shared by every stage: lines, ellipses and cubic Bezier chains.

Plain numpy. Points are float64 arrays of shape (N, 3) in whatever frame the curve was built in
(the world frame, metres, once it is in a ``curves.json``). Each primitive is immutable and carries
the persistent instance ``id`` (its B-rep edge index) and the ``sharp`` / ``seam`` flags.

Every primitive has its own parameter domain ``domain() -> (t0, t1)``:

- ``Line``: t in [0, 1], point(t) = p0 + t (p1 - p0);
- ``Ellipse``: t in [t0, t1] radians, point(t) = center + a cos(t) major + b sin(t) (normal x major);
- ``BezierChain``: t in [0, S] for S segments; segment k covers [k, k + 1].
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import ClassVar

import numpy as np

# Parameter samples per piece (a full ellipse, or one Bezier segment) used to tabulate arc length.
# The chord-length error falls as 1/n^2: 1024 keeps it near 1e-6 relative for a full circle.
_ARC_TABLE_SAMPLES = 1024


def _as_points(x, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if a.shape != (3,):
        raise ValueError(f"{name} must be a 3-vector, got shape {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"{name} must be finite, got {a.tolist()}")
    return a


@dataclass(frozen=True, eq=False)
class Curve:
    """Base class. Subclasses implement ``domain``, ``points`` and ``tangents``."""

    id: int
    sharp: bool = True
    seam: bool = False

    type: ClassVar[str] = ""

    # --- geometry every subclass provides -------------------------------------------------
    def domain(self) -> tuple[float, float]:
        raise NotImplementedError

    def points(self, t) -> np.ndarray:
        """Points at parameters ``t`` (scalar or (N,)), shape (N, 3)."""
        raise NotImplementedError

    def tangents(self, t) -> np.ndarray:
        """Derivative d point / d t at parameters ``t``, shape (N, 3) (not normalised)."""
        raise NotImplementedError

    def transformed(self, scale: float, rotation=None, translation=None) -> Curve:
        """The curve under p' = scale * R p + translation (R a proper rotation, default I)."""
        raise NotImplementedError

    # --- derived geometry -----------------------------------------------------------------
    def _arc_table(self) -> tuple[np.ndarray, np.ndarray]:
        """Parameters and cumulative arc length at a dense, uniform-in-t tabulation."""
        t0, t1 = self.domain()
        pieces = max(1, int(math.ceil(t1 - t0))) if self.type == "bezier" else 1
        n = _ARC_TABLE_SAMPLES * pieces + 1
        t = np.linspace(t0, t1, n)
        p = self.points(t)
        seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
        return t, np.concatenate([[0.0], np.cumsum(seg)])

    def length(self) -> float:
        """Arc length, in the units of the points."""
        return float(self._arc_table()[1][-1])

    def sample_params(self, spacing: float) -> np.ndarray:
        """Parameters of points spaced ``spacing`` apart along the curve, both ends included.

        The count is ceil(length / spacing) + 1, so consecutive points are at most ``spacing``
        apart (exactly equal steps of length / (count - 1)).
        """
        if not spacing > 0:
            raise ValueError(f"spacing must be positive, got {spacing}")
        t, s = self._arc_table()
        total = s[-1]
        count = int(math.ceil(total / spacing)) + 1 if total > 0 else 1
        targets = np.linspace(0.0, total, count)
        return np.interp(targets, s, t)

    def sample(self, spacing: float) -> np.ndarray:
        """Points uniformly spaced by arc length (at most ``spacing`` apart), shape (N, 3)."""
        return self.points(self.sample_params(spacing))

    def bbox(self) -> np.ndarray:
        """Axis-aligned bounding box [[xmin, ymin, zmin], [xmax, ymax, zmax]], shape (2, 3)."""
        t0, t1 = self.domain()
        p = self.points(np.linspace(t0, t1, 4 * _ARC_TABLE_SAMPLES + 1))
        return np.stack([p.min(axis=0), p.max(axis=0)])

    def endpoints(self) -> np.ndarray:
        """First and last point, shape (2, 3) (equal for a closed curve)."""
        return self.points(np.array(self.domain()))

    @property
    def closed(self) -> bool:
        e = self.endpoints()
        return bool(np.linalg.norm(e[0] - e[1]) <= 1e-9 * max(1.0, float(np.abs(e).max())))


def _rotation(rotation) -> np.ndarray:
    R = np.eye(3) if rotation is None else np.asarray(rotation, dtype=np.float64)
    if R.shape != (3, 3):
        raise ValueError(f"rotation must be 3x3, got shape {R.shape}")
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        raise ValueError("rotation must be a proper rotation matrix (orthonormal, det +1)")
    return R


def _translation(translation) -> np.ndarray:
    return np.zeros(3) if translation is None else _as_points(translation, "translation")


@dataclass(frozen=True, eq=False)
class Line(Curve):
    """The segment from ``p0`` to ``p1``."""

    p0: np.ndarray = field(default_factory=lambda: np.zeros(3))
    p1: np.ndarray = field(default_factory=lambda: np.zeros(3))

    type: ClassVar[str] = "line"

    def __post_init__(self):
        object.__setattr__(self, "p0", _as_points(self.p0, "p0"))
        object.__setattr__(self, "p1", _as_points(self.p1, "p1"))

    def domain(self):
        return (0.0, 1.0)

    def points(self, t):
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        return self.p0[None] + t[:, None] * (self.p1 - self.p0)[None]

    def tangents(self, t):
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        return np.repeat((self.p1 - self.p0)[None], t.shape[0], axis=0)

    def length(self):
        return float(np.linalg.norm(self.p1 - self.p0))

    def sample_params(self, spacing):
        if not spacing > 0:
            raise ValueError(f"spacing must be positive, got {spacing}")
        count = int(math.ceil(self.length() / spacing)) + 1 if self.length() > 0 else 1
        return np.linspace(0.0, 1.0, count)

    def bbox(self):
        p = np.stack([self.p0, self.p1])
        return np.stack([p.min(axis=0), p.max(axis=0)])

    def transformed(self, scale, rotation=None, translation=None):
        R, t = _rotation(rotation), _translation(translation)
        return replace(self, p0=scale * R @ self.p0 + t, p1=scale * R @ self.p1 + t)


@dataclass(frozen=True, eq=False)
class Ellipse(Curve):
    """An ellipse, circle or arc: center + a cos(t) major + b sin(t) (normal x major)."""

    center: np.ndarray = field(default_factory=lambda: np.zeros(3))
    normal: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    major: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0]))
    a: float = 1.0
    b: float = 1.0
    t0: float = 0.0
    t1: float = 2 * math.pi

    type: ClassVar[str] = "ellipse"

    def __post_init__(self):
        object.__setattr__(self, "center", _as_points(self.center, "center"))
        object.__setattr__(self, "normal", _as_points(self.normal, "normal"))
        object.__setattr__(self, "major", _as_points(self.major, "major"))
        object.__setattr__(self, "a", float(self.a))
        object.__setattr__(self, "b", float(self.b))
        object.__setattr__(self, "t0", float(self.t0))
        object.__setattr__(self, "t1", float(self.t1))

    @property
    def minor(self) -> np.ndarray:
        """Unit vector normal x major: the direction of the b axis."""
        return np.cross(self.normal, self.major)

    @property
    def is_circle(self) -> bool:
        return abs(self.a - self.b) <= 1e-9 * self.a

    def domain(self):
        return (self.t0, self.t1)

    def points(self, t):
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        return (self.center[None] + (self.a * np.cos(t))[:, None] * self.major[None]
                + (self.b * np.sin(t))[:, None] * self.minor[None])

    def tangents(self, t):
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        return ((-self.a * np.sin(t))[:, None] * self.major[None]
                + (self.b * np.cos(t))[:, None] * self.minor[None])

    def length(self):
        if self.is_circle:
            return self.a * (self.t1 - self.t0)
        return super().length()

    def transformed(self, scale, rotation=None, translation=None):
        R, t = _rotation(rotation), _translation(translation)
        return replace(self, center=scale * R @ self.center + t, normal=R @ self.normal,
                       major=R @ self.major, a=scale * self.a, b=scale * self.b)


@dataclass(frozen=True, eq=False)
class BezierChain(Curve):
    """A chain of cubic Bezier segments; ``segments`` has shape (S, 4, 3)."""

    segments: np.ndarray = field(default_factory=lambda: np.zeros((1, 4, 3)))

    type: ClassVar[str] = "bezier"

    def __post_init__(self):
        s = np.asarray(self.segments, dtype=np.float64)
        if s.ndim != 3 or s.shape[1:] != (4, 3) or s.shape[0] < 1:
            raise ValueError(f"segments must have shape (S, 4, 3) with S >= 1, got {s.shape}")
        if not np.all(np.isfinite(s)):
            raise ValueError("segments must be finite")
        object.__setattr__(self, "segments", s)

    def domain(self):
        return (0.0, float(self.segments.shape[0]))

    def _locate(self, t):
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        n = self.segments.shape[0]
        k = np.clip(np.floor(t).astype(np.int64), 0, n - 1)
        return self.segments[k], (t - k)[:, None]

    def points(self, t):
        c, u = self._locate(t)
        v = 1.0 - u
        return (v**3 * c[:, 0] + 3 * v**2 * u * c[:, 1] + 3 * v * u**2 * c[:, 2] + u**3 * c[:, 3])

    def tangents(self, t):
        c, u = self._locate(t)
        v = 1.0 - u
        return 3 * (v**2 * (c[:, 1] - c[:, 0]) + 2 * v * u * (c[:, 2] - c[:, 1])
                    + u**2 * (c[:, 3] - c[:, 2]))

    def transformed(self, scale, rotation=None, translation=None):
        R, t = _rotation(rotation), _translation(translation)
        return replace(self, segments=scale * self.segments @ R.T + t)


CURVE_TYPES: dict[str, type[Curve]] = {c.type: c for c in (Line, Ellipse, BezierChain)}
# Integer class of each curve type, shared by the loader, the model and the fitting module.
CURVE_CLASS_IDS: dict[str, int] = {"line": 0, "ellipse": 1, "bezier": 2}


def sample_curves(curves, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Sample many curves at ``spacing``: points (N, 3) float64 and their curve ids (N,) int64."""
    pts, ids = [], []
    for c in curves:
        p = c.sample(spacing)
        pts.append(p)
        ids.append(np.full(len(p), c.id, dtype=np.int64))
    if not pts:
        return np.zeros((0, 3)), np.zeros((0,), dtype=np.int64)
    return np.concatenate(pts), np.concatenate(ids)


def curves_bbox(curves) -> np.ndarray:
    """Bounding box of a collection of curves, shape (2, 3)."""
    boxes = np.stack([c.bbox() for c in curves])
    return np.stack([boxes[:, 0].min(axis=0), boxes[:, 1].max(axis=0)])
