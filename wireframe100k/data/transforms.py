"""Per-view resize and augmentation (random scale, crop, blur), consistent across every array of a
view and its intrinsics. numpy / OpenCV only.

A view is mapped by a scale and an integer shift, with pixel centres at integer coordinates
(docs/format.md section 1): ``x' = sx * (x + 0.5) - 0.5 - x0`` and ``y' = sy * (y + 0.5) - 0.5 - y0``,
where ``sx = Wr / W`` for the integer width ``Wr`` the image is resized to (so OpenCV's resize, which
uses the same centre convention, implements it exactly), and ``x0`` is the crop's left edge in the
resized image (negative: the image is padded). The intrinsics become ``K' = A K`` with
``A = [[sx, 0, 0.5 sx - 0.5 - x0], [0, sy, 0.5 sy - 0.5 - y0], [0, 0, 1]]``.

- RGB: area interpolation when shrinking, bilinear when enlarging; padding is black.
- depth and ``fg``: nearest (OpenCV ``INTER_NEAREST_EXACT``, centre-aligned); padding is 0 / False.
- curve pixels (sparse ``yx``): a source pixel covers ``[x - 0.5, x + 0.5]``; it lights every output
  pixel whose centre falls in the image of that footprint (exactly nearest-neighbour when
  enlarging), and always at least the output pixel nearest its centre, so shrinking never drops
  a curve pixel (thin curves stay connected).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class Augment:
    """The paper's view augmentations, drawn independently per view.

    ``scale``: [min, max] zoom factor on top of the resize to the output size (> 1 zooms in and
    crops; < 1 zooms out and pads); the crop / pad offset is uniform over the positions that
    keep the output inside the (resized) image, or the image inside the output.
    ``blur_p``: probability of a Gaussian blur of the RGB image with sigma uniform in
    ``blur_sigma`` (output pixels).
    """

    scale: tuple[float, float] = (0.8, 1.25)
    blur_p: float = 0.3
    blur_sigma: tuple[float, float] = (0.3, 1.5)

    def __post_init__(self):
        if not 0 < self.scale[0] <= self.scale[1]:
            raise ValueError(f"Augment.scale must be 0 < min <= max, got {self.scale}")
        if not 0 <= self.blur_p <= 1:
            raise ValueError(f"Augment.blur_p must be in [0, 1], got {self.blur_p}")
        if not 0 < self.blur_sigma[0] <= self.blur_sigma[1]:
            raise ValueError(f"Augment.blur_sigma must be 0 < min <= max, got {self.blur_sigma}")


@dataclass(frozen=True)
class ViewWarp:
    """Resize a ``width`` x ``height`` view to ``resized`` (Wr, Hr), then take the ``out`` (Wo, Ho)
    window whose top-left corner is ``offset`` (x0, y0) in the resized image; optional blur."""

    width: int
    height: int
    resized: tuple[int, int]
    offset: tuple[int, int]
    out: tuple[int, int]
    blur_sigma: float = 0.0

    @classmethod
    def plan(cls, width: int, height: int, size: tuple[int, int] | None = None,
             augment: Augment | None = None, rng: np.random.Generator | None = None) -> ViewWarp:
        """The warp of one view. ``size`` is the output (H, W) (default: unchanged). Without
        ``augment`` it is a plain resize; with it, ``rng`` draws the scale, offset and blur."""
        ho, wo = (height, width) if size is None else (int(size[0]), int(size[1]))
        if augment is None:
            return cls(width, height, (wo, ho), (0, 0), (wo, ho))
        if rng is None:
            raise ValueError("ViewWarp.plan: augment needs a generator")
        s = float(rng.uniform(*augment.scale))
        wr, hr = max(1, round(wo * s)), max(1, round(ho * s))

        def offset(r: int, o: int) -> int:
            return int(rng.integers(0, r - o + 1)) if r >= o else -int(rng.integers(0, o - r + 1))

        x0, y0 = offset(wr, wo), offset(hr, ho)
        blur = float(rng.uniform(*augment.blur_sigma)) if rng.random() < augment.blur_p else 0.0
        return cls(width, height, (wr, hr), (x0, y0), (wo, ho), blur)

    @property
    def scale(self) -> tuple[float, float]:
        return self.resized[0] / self.width, self.resized[1] / self.height

    @property
    def matrix(self) -> np.ndarray:
        """The 3x3 pixel map A (x, y, 1) -> (x', y', 1)."""
        sx, sy = self.scale
        x0, y0 = self.offset
        return np.array([[sx, 0.0, 0.5 * sx - 0.5 - x0], [0.0, sy, 0.5 * sy - 0.5 - y0], [0.0, 0.0, 1.0]])

    @property
    def identity(self) -> bool:
        return (self.resized == (self.width, self.height) == self.out and self.offset == (0, 0)
                and self.blur_sigma == 0)

    def K(self, K: np.ndarray) -> np.ndarray:
        return self.matrix @ np.asarray(K, dtype=np.float64)

    def _place(self, img: np.ndarray) -> np.ndarray:
        """The ``out`` window of the resized image, zero outside it."""
        (wo, ho), (x0, y0) = self.out, self.offset
        wr, hr = self.resized
        if x0 >= 0 and y0 >= 0 and x0 + wo <= wr and y0 + ho <= hr:
            return img[y0:y0 + ho, x0:x0 + wo]
        out = np.zeros((ho, wo) + img.shape[2:], img.dtype)
        sx0, sy0, dx0, dy0 = max(x0, 0), max(y0, 0), max(-x0, 0), max(-y0, 0)
        w, h = min(wr - sx0, wo - dx0), min(hr - sy0, ho - dy0)
        if w > 0 and h > 0:
            out[dy0:dy0 + h, dx0:dx0 + w] = img[sy0:sy0 + h, sx0:sx0 + w]
        return out

    def _resize(self, img: np.ndarray, nearest: bool) -> np.ndarray:
        if self.resized == (self.width, self.height):
            return img
        if nearest:
            interp = cv2.INTER_NEAREST_EXACT
        else:
            interp = cv2.INTER_AREA if self.resized[0] < self.width else cv2.INTER_LINEAR
        return cv2.resize(img, self.resized, interpolation=interp)

    def rgb(self, rgb: np.ndarray) -> np.ndarray:
        """(H, W, 3) uint8 -> (Ho, Wo, 3) uint8."""
        out = self._place(self._resize(rgb, nearest=False))
        if self.blur_sigma > 0:
            out = cv2.GaussianBlur(out, (0, 0), self.blur_sigma)
        return out

    def depth(self, depth: np.ndarray) -> np.ndarray:
        """(H, W) float32 -> (Ho, Wo) float32, nearest, 0 where padded."""
        return self._place(self._resize(depth, nearest=True))

    def mask(self, m: np.ndarray) -> np.ndarray:
        """(H, W) bool -> (Ho, Wo) bool, nearest, False where padded."""
        return self._place(self._resize(m.view(np.uint8), nearest=True)).view(bool)

    def pixels(self, yx: np.ndarray, ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Curve pixels ``yx`` (N, 2) with ``ids`` (N,) -> the output's pixels, int64, unique per
        id, sorted by (id, y, x); pixels that leave the output are dropped."""
        if self.resized == (self.width, self.height) and self.offset == (0, 0) and self.out == self.resized:
            return yx.astype(np.int64), ids.astype(np.int64)
        (sx, sy), (x0, y0) = self.scale, self.offset
        ys, xs, idl = [], [], []
        ry, ny = _covered(yx[:, 0].astype(np.float64), sy, y0)
        rx, nx = _covered(yx[:, 1].astype(np.float64), sx, x0)
        for dy in range(int(ny.max(initial=1))):
            for dx in range(int(nx.max(initial=1))):
                keep = (dy < ny) & (dx < nx)
                ys.append(ry[keep] + dy)
                xs.append(rx[keep] + dx)
                idl.append(ids[keep])
        y, x, i = (np.concatenate(a).astype(np.int64) for a in (ys, xs, idl))
        wo, ho = self.out
        ok = (y >= 0) & (y < ho) & (x >= 0) & (x < wo)
        y, x, i = y[ok], x[ok], i[ok]
        key = np.unique((i * ho + y) * wo + x)
        i, rest = np.divmod(key, ho * wo)
        y, x = np.divmod(rest, wo)
        return np.stack([y, x], axis=1), i


def _covered(c: np.ndarray, s: float, c0: int) -> tuple[np.ndarray, np.ndarray]:
    """First output pixel and count of output pixels lit by source pixels ``c`` along one axis."""
    lo = s * c - 0.5 - c0                  # image of the footprint's near edge, c - 0.5
    hi = s * (c + 1.0) - 0.5 - c0          # image of its far edge, c + 0.5
    first = np.ceil(lo - 1e-9)
    last = np.ceil(hi - 1e-9) - 1
    near = np.floor(s * (c + 0.5) - 0.5 - c0 + 0.5)  # output pixel nearest the source centre
    first = np.minimum(first, near)
    last = np.maximum(last, near)
    return first.astype(np.int64), (last - first + 1).astype(np.int64)

