"""Curve-biased pixel sampling for training losses: more points on and around the ground-truth
curves than elsewhere. Works on numpy arrays (with a ``numpy.random.Generator``) or torch tensors
(with a ``torch.Generator`` on the tensor's device); torch is imported only for torch input.

Of ``n`` points per image, ``round(curve_ratio * n)`` are drawn uniformly (with replacement) from
the *curve band* (the pixels within ``radius`` px, Euclidean, of a curve pixel) and the rest
uniformly from the ``valid`` pixels (default: the whole image). An image without curve pixels
(or an empty band inside ``valid``) gets all ``n`` from the uniform part.
"""

from __future__ import annotations

import numpy as np


def disk(radius: int) -> np.ndarray:
    """(2r+1, 2r+1) uint8 structuring element: offsets with dy^2 + dx^2 <= r^2."""
    r = int(radius)
    y, x = np.mgrid[-r:r + 1, -r:r + 1]
    return (y * y + x * x <= r * r).astype(np.uint8)


def sample_points(curve_mask, n: int, *, generator, curve_ratio: float = 0.5, radius: int = 2, valid=None):
    """Draw ``n`` pixels per image of ``curve_mask`` (..., H, W) bool (e.g. the union of a view's
    instance masks, ``curve_masks.any(dim=-3)``).

    Returns ``yx`` (..., n, 2) int64 (row, column) and ``near_curve`` (..., n) bool (drawn from the
    curve band), numpy or torch like the input. ``valid`` (..., H, W) bool limits both parts
    (e.g. to padded views' real pixels); an image with no valid pixel gets uniform pixels.
    """
    if not 0 <= curve_ratio <= 1:
        raise ValueError(f"curve_ratio must be in [0, 1], got {curve_ratio}")
    if radius < 0 or n < 0:
        raise ValueError(f"radius and n must be >= 0, got {radius}, {n}")
    if type(curve_mask).__module__.startswith("torch"):
        return _sample_torch(curve_mask, n, generator, curve_ratio, radius, valid)
    return _sample_numpy(np.asarray(curve_mask, bool), n, generator, curve_ratio, radius, valid)


def _sample_numpy(mask, n, rng: np.random.Generator, ratio, radius, valid):
    import cv2

    lead, (H, W) = mask.shape[:-2], mask.shape[-2:]
    flat = mask.reshape(-1, H, W)
    if valid is None:
        vflat = np.ones_like(flat)
    else:
        vflat = np.broadcast_to(np.asarray(valid, bool), mask.shape).reshape(-1, H, W)
    n_c = int(round(ratio * n))
    yx = np.empty((len(flat), n, 2), np.int64)
    near = np.zeros((len(flat), n), bool)
    k = disk(radius)
    for b in range(len(flat)):
        band = cv2.dilate(flat[b].view(np.uint8), k).astype(bool) & vflat[b] if radius else flat[b] & vflat[b]
        band_idx = np.flatnonzero(band)
        valid_idx = np.flatnonzero(vflat[b])
        if len(valid_idx) == 0:
            valid_idx = np.arange(H * W)
        m = n_c if len(band_idx) else 0
        idx = np.concatenate([band_idx[rng.integers(0, max(1, len(band_idx)), m)],
                              valid_idx[rng.integers(0, len(valid_idx), n - m)]])
        yx[b, :, 0], yx[b, :, 1] = np.divmod(idx, W)
        near[b, :m] = True
    return yx.reshape(*lead, n, 2), near.reshape(*lead, n)


def _sample_torch(mask, n, gen, ratio, radius, valid):
    import torch
    import torch.nn.functional as F

    lead, (H, W) = mask.shape[:-2], mask.shape[-2:]
    flat = mask.reshape(-1, 1, H, W).bool()
    B = flat.shape[0]
    if valid is None:
        vflat = torch.ones(B, H * W, dtype=torch.bool, device=mask.device)
    else:
        vflat = torch.as_tensor(valid, device=mask.device).bool().expand(mask.shape).reshape(B, H * W)
    if radius:
        k = torch.from_numpy(disk(radius)).to(mask.device, torch.float32)[None, None]
        band = F.conv2d(flat.float(), k, padding=int(radius)) > 0.5
    else:
        band = flat
    band = band.reshape(B, H * W) & vflat
    # rows with no valid pixel fall back to the whole image
    vflat = vflat | ~vflat.any(dim=1, keepdim=True)
    n_c = int(round(ratio * n))
    has_band = band.any(dim=1)
    weights_c = torch.where(has_band[:, None], band, vflat).float()
    idx_c = torch.multinomial(weights_c, n_c, replacement=True, generator=gen) if n_c else \
        torch.zeros(B, 0, dtype=torch.int64, device=mask.device)
    idx_u = torch.multinomial(vflat.float(), n - n_c, replacement=True, generator=gen) if n > n_c else \
        torch.zeros(B, 0, dtype=torch.int64, device=mask.device)
    idx = torch.cat([idx_c, idx_u], dim=1)
    near = torch.zeros(B, n, dtype=torch.bool, device=mask.device)
    near[:, :n_c] = has_band[:, None]
    yx = torch.stack([torch.div(idx, W, rounding_mode="floor"), idx % W], dim=-1)
    return yx.reshape(*lead, n, 2), near.reshape(*lead, n)
