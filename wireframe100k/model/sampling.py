"""Curve-biased point sampling for the mask losses (Mask2Former computes them on sampled points).

Curve pixels are rare (about 1 % of a view), so uniform points would almost never land on a curve.
A share ``curve_ratio`` of each view's points is drawn uniformly among the pixels within ``near_px``
of any ground-truth curve pixel (on and around the curves, where the mask boundary is decided), the
rest uniformly over the image. Randomness comes from the ``torch.Generator`` passed in only.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor


def curve_biased_points(curve_union: Tensor, n: int, curve_ratio: float, near_px: int,
                        generator: torch.Generator) -> Tensor:
    """Flat pixel indices (V, n) int64 into H*W, drawn with replacement.

    curve_union (V, H, W) bool: any curve instance present at the pixel. A view without curve
    pixels gets all ``n`` points uniformly.
    """
    if not 0.0 <= curve_ratio <= 1.0:
        raise ValueError(f"curve_ratio must be in [0, 1], got {curve_ratio}")
    V, H, W = curve_union.shape
    dev = curve_union.device
    near = curve_union.float()[:, None]
    if near_px > 0:
        near = F.max_pool2d(near, 2 * near_px + 1, 1, near_px)
    near = near.reshape(V, H * W)
    n_near = int(round(curve_ratio * n))
    has = near.sum(1) > 0
    # Views without curves sample "near" points uniformly too (all weights equal).
    weights = torch.where(has[:, None], near, torch.ones_like(near))
    idx_near = torch.multinomial(weights.cpu(), n_near, replacement=True, generator=generator).to(dev) \
        if n_near else torch.zeros(V, 0, dtype=torch.long, device=dev)
    idx_uni = torch.randint(0, H * W, (V, n - n_near), generator=generator).to(dev)
    return torch.cat([idx_near, idx_uni], 1)
