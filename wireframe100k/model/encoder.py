"""View encoders: multi-view images in, multi-scale features out. The backbone is pluggable.

Two interfaces, both shaped on (B, V, ...) tensors, B samples of V views each:

- ``ViewEncoder`` (what the rest of the model consumes): ``forward(images, view_valid)`` with
  ``images`` (B, V, 3, H, W) normalised (ImageNet mean/std), H and W multiples of 32, and
  ``view_valid`` (B, V) bool, returns ``EncoderOutput``: ``features`` at strides (4, 8, 16, 32),
  each (B, V, C_i, H/s, W/s) with C_i = ``channels[i]``, and ``depth`` (B, V, 1, H, W) metres when
  the backbone predicts depth (VGGT's depth head), else None (the sample's depth is used instead).
- ``TokenEncoder`` (the adapter point for pretrained ViTs): ``forward(images)`` on (B, V, 3, H, W)
  with H, W multiples of ``patch_size`` returns ``TokenOutput``: ``tokens`` (B, V, H/p, W/p,
  ``embed_dim``) and optional ``depth``. ``TokenPyramid`` turns any TokenEncoder into a
  ViewEncoder (a ViTDet-style simple feature pyramid). ``DinoV2Tokens`` makes a TokenEncoder of
  any module with DINOv2's hub interface (``patch_size``, ``embed_dim``, ``forward_features(x)
  -> {"x_norm_patchtokens": (N, h*w, C)}``); ``TinyViT`` has that interface and trains from
  scratch, and ``load_dinov2`` builds the real one from a local clone and weights file. A VGGT
  aggregator drops in the same way (docs/model.md): it already attends across views and has a
  depth head, so its wrapper returns its last-layer patch tokens and its depth.

Both built-in encoders end with ``CrossViewMixer``: transformer layers over the coarsest tokens of
all views together (VGGT's "global attention"), so every view's features see the other views.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Protocol

import torch
import torch.nn.functional as F
from torch import Tensor, nn

STRIDES = (4, 8, 16, 32)
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


class EncoderOutput(NamedTuple):
    features: list  # [(B, V, C_i, H/s_i, W/s_i)] for STRIDES
    depth: Tensor | None  # (B, V, 1, H, W) metres, or None


class TokenOutput(NamedTuple):
    tokens: Tensor  # (B, V, h, w, C)
    depth: Tensor | None  # (B, V, 1, H, W) metres, or None


class ViewEncoder(Protocol):
    channels: tuple

    def __call__(self, images: Tensor, view_valid: Tensor) -> EncoderOutput: ...


class TokenEncoder(Protocol):
    patch_size: int
    embed_dim: int

    def __call__(self, images: Tensor) -> TokenOutput: ...


def sine_position(h: int, w: int, dim: int, device=None) -> Tensor:
    """DETR's normalised 2D sine position encoding, (h*w, dim); dim divisible by 4."""
    ys = (torch.arange(h, device=device, dtype=torch.float32) + 0.5) / h * 2 * math.pi
    xs = (torch.arange(w, device=device, dtype=torch.float32) + 0.5) / w * 2 * math.pi
    n = dim // 4
    freq = 10000 ** (torch.arange(n, device=device, dtype=torch.float32) / n)
    py, px = ys[:, None] / freq, xs[:, None] / freq  # (h, n), (w, n)
    py = torch.cat([py.sin(), py.cos()], 1)[:, None, :].expand(h, w, 2 * n)
    px = torch.cat([px.sin(), px.cos()], 1)[None, :, :].expand(h, w, 2 * n)
    return torch.cat([py, px], -1).reshape(h * w, 4 * n)


def conv_gn(cin: int, cout: int, k: int = 3, stride: int = 1, act: bool = True) -> nn.Sequential:
    layers = [nn.Conv2d(cin, cout, k, stride, k // 2, bias=False), nn.GroupNorm(_groups(cout), cout)]
    if act:
        layers.append(nn.ReLU(inplace=True))
    return nn.Sequential(*layers)


def _groups(c: int) -> int:
    return math.gcd(c, 8)


class ResBlock(nn.Module):
    def __init__(self, c: int):
        super().__init__()
        self.body = nn.Sequential(conv_gn(c, c), conv_gn(c, c, act=False))

    def forward(self, x):
        return F.relu(x + self.body(x))


class CrossViewMixer(nn.Module):
    """Pre-norm transformer layers over the tokens of all valid views of a sample at once."""

    def __init__(self, dim: int, heads: int, layers: int):
        super().__init__()
        self.layers = nn.ModuleList(
            nn.TransformerEncoderLayer(dim, heads, 4 * dim, dropout=0.0, batch_first=True, norm_first=True)
            for _ in range(layers))

    def forward(self, x: Tensor, view_valid: Tensor) -> Tensor:
        """x (B, V, C, h, w) -> same shape."""
        if not self.layers:
            return x
        B, V, C, h, w = x.shape
        t = x.permute(0, 1, 3, 4, 2).reshape(B, V * h * w, C)
        t = t + sine_position(h, w, C, x.device).repeat(V, 1)[None]
        pad = (~view_valid)[:, :, None].expand(B, V, h * w).reshape(B, V * h * w)
        for layer in self.layers:
            t = layer(t, src_key_padding_mask=pad)
        return t.reshape(B, V, h, w, C).permute(0, 1, 4, 2, 3)


class ConvEncoder(nn.Module):
    """Small residual CNN trained from scratch: strides 4, 8, 16, 32 with ``channels``."""

    def __init__(self, channels=(32, 64, 96, 128), heads: int = 4, cross_view_layers: int = 1):
        super().__init__()
        self.channels = tuple(channels)
        c0 = channels[0]
        self.stem = nn.Sequential(conv_gn(3, c0 // 2, stride=2), conv_gn(c0 // 2, c0, stride=2), ResBlock(c0))
        self.stages = nn.ModuleList(
            nn.Sequential(conv_gn(channels[i - 1], channels[i], stride=2), ResBlock(channels[i]))
            for i in range(1, 4))
        self.mixer = CrossViewMixer(channels[3], heads, cross_view_layers)

    def forward(self, images: Tensor, view_valid: Tensor) -> EncoderOutput:
        B, V = images.shape[:2]
        x = self.stem(images.flatten(0, 1))
        feats = [x]
        for stage in self.stages:
            x = stage(x)
            feats.append(x)
        feats = [f.unflatten(0, (B, V)) for f in feats]
        feats[-1] = self.mixer(feats[-1], view_valid)
        return EncoderOutput(feats, None)


class TinyViT(nn.Module):
    """A small ViT with DINOv2's hub interface, trained from scratch (the "vit" encoder)."""

    def __init__(self, dim: int = 192, depth: int = 4, heads: int = 3, patch: int = 16):
        super().__init__()
        self.patch_size, self.embed_dim = patch, dim
        self.patch_embed = nn.Conv2d(3, dim, patch, patch)
        self.blocks = nn.ModuleList(
            nn.TransformerEncoderLayer(dim, heads, 4 * dim, dropout=0.0, batch_first=True, norm_first=True)
            for _ in range(depth))
        self.norm = nn.LayerNorm(dim)

    def forward_features(self, x: Tensor) -> dict:
        """x (N, 3, H, W) -> {"x_norm_patchtokens": (N, H/p * W/p, dim)}."""
        t = self.patch_embed(x)
        h, w = t.shape[-2:]
        t = t.flatten(2).transpose(1, 2) + sine_position(h, w, self.embed_dim, x.device)[None]
        for blk in self.blocks:
            t = blk(t)
        return {"x_norm_patchtokens": self.norm(t)}


class DinoV2Tokens(nn.Module):
    """TokenEncoder over a per-frame ViT with DINOv2's ``forward_features`` interface."""

    def __init__(self, vit: nn.Module, freeze: bool = False):
        super().__init__()
        self.vit = vit
        self.patch_size = int(vit.patch_size)
        self.embed_dim = int(vit.embed_dim)
        self.freeze = freeze
        if freeze:
            self.vit.requires_grad_(False)

    def forward(self, images: Tensor) -> TokenOutput:
        B, V, _, H, W = images.shape
        p = self.patch_size
        with torch.set_grad_enabled(torch.is_grad_enabled() and not self.freeze):
            t = self.vit.forward_features(images.flatten(0, 1))["x_norm_patchtokens"]
        return TokenOutput(t.reshape(B, V, H // p, W // p, self.embed_dim), None)


class TokenPyramid(nn.Module):
    """ViewEncoder from a TokenEncoder: tokens resampled to stride 16, mixed across views, then a
    simple feature pyramid (deconvolutions up to strides 8 and 4, a strided conv down to 32)."""

    def __init__(self, tokens: nn.Module, channels=(32, 64, 96, 128), heads: int = 4, cross_view_layers: int = 1):
        super().__init__()
        self.tokens = tokens
        self.channels = tuple(channels)
        c4, c8, c16, c32 = channels
        self.proj = nn.Sequential(nn.Conv2d(tokens.embed_dim, c16, 1), nn.GroupNorm(_groups(c16), c16))
        self.mixer = CrossViewMixer(c16, heads, cross_view_layers)
        self.to8 = nn.Sequential(nn.ConvTranspose2d(c16, c8, 2, 2), nn.GroupNorm(_groups(c8), c8),
                                 nn.ReLU(inplace=True))
        self.to4 = nn.Sequential(nn.ConvTranspose2d(c8, c4, 2, 2), nn.GroupNorm(_groups(c4), c4), nn.ReLU(inplace=True))
        self.to32 = conv_gn(c16, c32, stride=2)

    def forward(self, images: Tensor, view_valid: Tensor) -> EncoderOutput:
        B, V, _, H, W = images.shape
        p = self.tokens.patch_size
        # Resize so the token grid is the stride-16 grid: (H/16) patches of p pixels each.
        x = images.flatten(0, 1)
        if p != 16:
            x = F.interpolate(x, size=(H // 16 * p, W // 16 * p), mode="bilinear", align_corners=False)
        out = self.tokens(x.unflatten(0, (B, V)))
        t = out.tokens.permute(0, 1, 4, 2, 3).flatten(0, 1)  # (BV, C, H/16, W/16)
        f16 = self.mixer(self.proj(t).unflatten(0, (B, V)), view_valid).flatten(0, 1)
        f8 = self.to8(f16)
        f4 = self.to4(f8)
        f32 = self.to32(f16)
        feats = [f.unflatten(0, (B, V)) for f in (f4, f8, f16, f32)]
        depth = out.depth
        if depth is not None and depth.shape[-2:] != (H, W):
            depth = F.interpolate(depth.flatten(0, 1), size=(H, W), mode="nearest").unflatten(0, (B, V))
        return EncoderOutput(feats, depth)


def load_dinov2(repo_dir: str, arch: str, weights: str) -> nn.Module:
    """A DINOv2 ViT built from a local clone of its repository and a local weights file
    (nothing is downloaded: ``torch.hub`` with ``source="local"``, ``pretrained=False``)."""
    vit = torch.hub.load(repo_dir, arch, source="local", pretrained=False)
    vit.load_state_dict(torch.load(weights, map_location="cpu", weights_only=True))
    return vit


def build_encoder(cfg) -> nn.Module:
    """The ViewEncoder named by ``cfg.encoder`` (a ``config.ModelConfig``)."""
    ch, heads, xl = cfg.encoder_channels, cfg.heads, cfg.cross_view_layers
    if cfg.encoder == "conv":
        return ConvEncoder(ch, heads, xl)
    if cfg.encoder == "vit":
        vit = TinyViT(cfg.vit_dim, cfg.vit_depth, cfg.vit_heads, cfg.vit_patch)
        return TokenPyramid(DinoV2Tokens(vit), ch, heads, xl)
    if cfg.encoder == "dinov2":
        if not (cfg.dinov2_repo and cfg.dinov2_weights):
            raise ValueError("encoder 'dinov2' needs dinov2_repo (local clone) and dinov2_weights (local .pth)")
        vit = load_dinov2(cfg.dinov2_repo, cfg.dinov2_arch, cfg.dinov2_weights)
        return TokenPyramid(DinoV2Tokens(vit, cfg.freeze_encoder), ch, heads, xl)
    raise ValueError(f"unknown encoder {cfg.encoder!r} (conv, vit, dinov2)")
