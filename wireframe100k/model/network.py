"""``CurveNet``: encoder -> depth-aware pixel decoder -> multi-view query decoder.

Input: ``images`` (B, V, 3, H, W) float [0, 1], ``depth`` (B, V, 1, H, W) metres (0 = no hit, may
be None when the encoder predicts depth or depth fusion is off), ``view_valid`` (B, V) bool. Any
H, W: inputs are zero-padded to multiples of 32 and every output is in padded coordinates
(``CurveOutput.size`` is the unpadded (H, W); pixel (y, x) keeps its index).

Output: per decoder layer, class logits (B, Q, 4; ``config.NONE_CLASS`` = 3) and mask embeddings
(B, Q, E). The mask logit of query q at pixel p of view v is ``<mask_embed[q], pixel_emb[v, :, p]>``;
``pixel_embedding`` computes the full-resolution embeddings for all or some views.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from .config import ModelConfig
from .encoder import IMAGENET_MEAN, IMAGENET_STD, build_encoder
from .pixel_decoder import PixelDecoder
from .query_decoder import QueryDecoder


class CurveOutput(NamedTuple):
    layers: list        # [(class_logits (B, Q, 4), mask_embed (B, Q, E))], last = final
    p4: Tensor          # (B, V, D, Hp/4, Wp/4)
    mask_lo: Tensor     # (B, V, E, Hp/4, Wp/4)
    images: Tensor      # (B, V, 3, Hp, Wp) normalised, padded
    size: tuple         # unpadded (H, W)

    @property
    def class_logits(self) -> Tensor:
        return self.layers[-1][0]

    @property
    def mask_embed(self) -> Tensor:
        return self.layers[-1][1]


class CurveNet(nn.Module):
    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.cfg = cfg
        self.encoder = build_encoder(cfg)
        self.pixel_decoder = PixelDecoder(self.encoder.channels, cfg.hidden_dim, cfg.mask_dim, cfg.depth_fusion)
        self.query_decoder = QueryDecoder(cfg.hidden_dim, cfg.mask_dim, cfg.heads, cfg.ffn_dim, cfg.dec_layers,
                                          cfg.queries, cfg.full_attn_layers, cfg.mask_dilation)
        self.register_buffer("mean", torch.tensor(IMAGENET_MEAN).view(1, 1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(IMAGENET_STD).view(1, 1, 3, 1, 1), persistent=False)

    def forward(self, images: Tensor, depth: Tensor | None, view_valid: Tensor | None = None) -> CurveOutput:
        B, V, _, H, W = images.shape
        if view_valid is None:
            view_valid = torch.ones(B, V, dtype=torch.bool, device=images.device)
        ph, pw = -H % 32, -W % 32
        x = (images - self.mean) / self.std
        # Padding and padded views are zero after normalisation: they carry no image signal.
        x = x * view_valid[:, :, None, None, None]
        x = F.pad(x, (0, pw, 0, ph))
        if depth is not None:
            depth = F.pad(depth * view_valid[:, :, None, None, None], (0, pw, 0, ph))
        enc = self.encoder(x, view_valid)
        pix = self.pixel_decoder(enc.features, enc.depth if enc.depth is not None else depth)
        layers = self.query_decoder(pix.memory, pix.mask_lo, view_valid)
        return CurveOutput(layers, pix.p4, pix.mask_lo, x, (H, W))

    def pixel_embedding(self, out: CurveOutput, b: int | None = None, views=None) -> Tensor:
        """Full-resolution per-pixel embeddings: (B, V, E, Hp, Wp), or for sample ``b`` and the
        view indices ``views`` (a list or slice) only: (v, E, Hp, Wp)."""
        if b is None:
            B, V = out.images.shape[:2]
            e = self.pixel_decoder.fine(out.images.flatten(0, 1), out.p4.flatten(0, 1), out.mask_lo.flatten(0, 1))
            return e.unflatten(0, (B, V))
        views = slice(None) if views is None else views
        return self.pixel_decoder.fine(out.images[b, views], out.p4[b, views], out.mask_lo[b, views])


def build_model(cfg: ModelConfig, seed: int) -> CurveNet:
    """A ``CurveNet`` whose initial weights depend on ``seed`` only (the global torch RNG state is
    restored afterwards, so nothing else is affected)."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        return CurveNet(cfg)
