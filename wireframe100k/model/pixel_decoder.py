"""Multi-scale pixel decoder with depth-aware enhancement, and the per-pixel mask embeddings.

- An FPN (top-down, lateral 1x1 convs) over the encoder's strides 4..32 gives ``hidden_dim``
  features at every scale. Depth-aware enhancement (the paper's): at each scale, features of the
  view's depth are added by MLP fusion, ``F + MLP([F, phi(D)])``, the last layer zero-initialised
  so training starts from the plain FPN. ``D`` is the backbone's predicted depth when it has a
  depth head, else the sample's depth.
- ``memory``: the strides 32, 16, 8 features, coarse to fine, for the query decoder (Mask2Former's
  round-robin over three scales).
- ``mask_lo`` (stride 4) gives the masks that guide masked attention; ``fine(...)`` the full
  resolution embeddings (curves are 1-3 px wide, too thin for stride 4): a light upsampling head
  with skips from a shallow stem on the image, plus ``mask_lo`` upsampled. ``fine`` runs per view
  chunk, so prediction over 50 views never holds 50 full-resolution embedding maps at once.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from .encoder import conv_gn


class PixelOutput(NamedTuple):
    memory: list      # [(B, V, D, H/s, W/s)] for s = 32, 16, 8
    p4: Tensor        # (B, V, D, H/4, W/4)
    mask_lo: Tensor   # (B, V, E, H/4, W/4)


def depth_features(depth: Tensor, size) -> Tensor:
    """Scale-free depth features at ``size`` (h, w): (N, 2, h, w) = (log(d / median d), valid).

    depth (B, V, 1, H, W) metres, 0 = no hit. The median is over the valid pixels of all views of
    a sample, so the features do not depend on the camera distance. Pooling averages valid pixels
    only; the second channel is the valid fraction of each cell.
    """
    B, V = depth.shape[:2]
    valid = (depth > 0).float()
    flat = torch.where(depth > 0, depth, torch.nan).reshape(B, -1)
    med = torch.nanmedian(flat, dim=1).values.nan_to_num(1.0).clamp_min(1e-6)
    rel = torch.log(depth.clamp_min(1e-6) / med[:, None, None, None, None]).clamp(-3, 3) * valid
    rel, valid = rel.flatten(0, 1), valid.flatten(0, 1)
    if rel.shape[-2:] != tuple(size):
        rel = F.adaptive_avg_pool2d(rel, size)
        valid = F.adaptive_avg_pool2d(valid, size)
        rel = rel / valid.clamp_min(1e-6)
    return torch.cat([rel, valid], 1)


class DepthFusion(nn.Module):
    """``F + MLP([F, phi(D)])`` with 1x1 convolutions; zero-initialised output."""

    def __init__(self, dim: int):
        super().__init__()
        self.phi = nn.Sequential(nn.Conv2d(2, dim, 1), nn.ReLU(inplace=True), nn.Conv2d(dim, dim, 1))
        self.fuse = nn.Sequential(nn.Conv2d(2 * dim, dim, 1), nn.ReLU(inplace=True), nn.Conv2d(dim, dim, 1))
        nn.init.zeros_(self.fuse[-1].weight)
        nn.init.zeros_(self.fuse[-1].bias)

    def forward(self, feat: Tensor, dfeat: Tensor) -> Tensor:
        return feat + self.fuse(torch.cat([feat, self.phi(dfeat)], 1))


class PixelDecoder(nn.Module):
    def __init__(self, in_channels, dim: int = 64, mask_dim: int = 64, depth_fusion: bool = True):
        super().__init__()
        self.lateral = nn.ModuleList(conv_gn(c, dim, k=1, act=False) for c in in_channels)
        self.output = nn.ModuleList(conv_gn(dim, dim) for _ in in_channels)
        self.fusion = nn.ModuleList(DepthFusion(dim) for _ in in_channels) if depth_fusion else None
        self.mask_lo = nn.Conv2d(dim, mask_dim, 1)
        # Full-resolution head: stem on the image (strides 1, 2), two upsampling steps.
        self.stem1 = conv_gn(3, 16)
        self.stem2 = conv_gn(16, 32, stride=2)
        self.up2 = conv_gn(dim + 32, 32)
        self.up1 = conv_gn(32 + 16, 16)
        self.mask_hi = nn.Conv2d(16, mask_dim, 1)

    def forward(self, features, depth) -> PixelOutput:
        """features: the encoder's [(B, V, C_i, H/s, W/s)] for s = 4..32; depth (B, V, 1, H, W) or
        None (only allowed without depth fusion)."""
        B, V = features[0].shape[:2]
        if self.fusion is not None and depth is None:
            raise ValueError("depth-aware enhancement needs depth: the sample's or the backbone's")
        outs = [None] * 4
        top = None
        for i in (3, 2, 1, 0):
            x = self.lateral[i](features[i].flatten(0, 1))
            if top is not None:
                x = x + F.interpolate(top, size=x.shape[-2:], mode="nearest")
            x = self.output[i](x)
            if self.fusion is not None:
                x = self.fusion[i](x, depth_features(depth, x.shape[-2:]))
            outs[i] = top = x
        p4 = outs[0]
        mask_lo = self.mask_lo(p4)
        memory = [outs[i].unflatten(0, (B, V)) for i in (3, 2, 1)]
        return PixelOutput(memory, p4.unflatten(0, (B, V)), mask_lo.unflatten(0, (B, V)))

    def fine(self, images: Tensor, p4: Tensor, mask_lo: Tensor) -> Tensor:
        """Full-resolution per-pixel embeddings (N, E, H, W) of N views: images (N, 3, H, W)
        normalised, p4 (N, D, H/4, W/4) and mask_lo (N, E, H/4, W/4) of the same views."""
        s1 = self.stem1(images)
        s2 = self.stem2(s1)
        x = self.up2(torch.cat([F.interpolate(p4, size=s2.shape[-2:], mode="bilinear", align_corners=False), s2], 1))
        x = self.up1(torch.cat([F.interpolate(x, size=s1.shape[-2:], mode="bilinear", align_corners=False), s1], 1))
        lo = F.interpolate(mask_lo, size=s1.shape[-2:], mode="bilinear", align_corners=False)
        return lo + self.mask_hi(x)
