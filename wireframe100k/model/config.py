"""Model, loss and training settings (plain dataclasses, JSON-able, stored in every checkpoint).

The recipe (``wireframe100k.recipe``) describes how a dataset is built; these describe how the
model is built and trained, so they live with the model and travel inside its checkpoints.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields

from ..curves import CURVE_CLASS_IDS

# Class ids: ``wireframe100k.curves.CURVE_CLASS_IDS`` (line 0, ellipse 1, bezier 2) plus "none".
NONE_CLASS = len(CURVE_CLASS_IDS)
NUM_CLASSES = NONE_CLASS + 1


@dataclass(frozen=True)
class ModelConfig:
    """Architecture. Strides are relative to the (padded) input image."""

    encoder: str = "conv"       # conv | vit | dinov2 (encoder.py)
    encoder_channels: tuple = (32, 64, 96, 128)  # conv encoder, strides 4, 8, 16, 32
    vit_dim: int = 192          # from-scratch ViT ("vit") width, depth, heads, patch size
    vit_depth: int = 4
    vit_heads: int = 3
    vit_patch: int = 16
    dinov2_repo: str | None = None     # local clone of facebookresearch/dinov2 (torch.hub source)
    dinov2_arch: str = "dinov2_vits14"
    dinov2_weights: str | None = None  # local .pth state dict
    freeze_encoder: bool = False
    cross_view_layers: int = 1  # global attention over all views' coarsest tokens (VGGT-like)
    hidden_dim: int = 64
    mask_dim: int = 64
    heads: int = 4
    ffn_dim: int = 256
    dec_layers: int = 6
    full_attn_layers: int = 2   # curve-aware attention: full cross-attention in the first layers
    mask_dilation: int = 1      # dilation (cells at stride 4) of predicted masks before masking
    queries: int = 64
    depth_fusion: bool = True

    def to_dict(self) -> dict:
        d = asdict(self)
        d["encoder_channels"] = list(self.encoder_channels)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> ModelConfig:
        d = {k: v for k, v in d.items() if k in {f.name for f in fields(cls)}}
        if "encoder_channels" in d:
            d["encoder_channels"] = tuple(d["encoder_channels"])
        return cls(**d)


@dataclass(frozen=True)
class LossConfig:
    """Loss weights and the point sampling they are computed on."""

    class_weight: float = 2.0
    none_weight: float = 0.1        # weight of the "none" class in the class loss (DETR eos_coef)
    mask_weight: float = 5.0        # class-balanced weighted BCE on sampled points
    dice_weight: float = 2.0        # dice on sampled points
    cldice_weight: float = 1.0      # clDice on the dense masks of matched queries
    depth_weight: float = 1.0       # curve-depth consistency on the same dense masks
    cost_class: float = 2.0         # Hungarian matching cost weights
    cost_mask: float = 5.0
    cost_dice: float = 5.0
    points_per_view: int = 4096
    curve_ratio: float = 0.75       # share of sampled points on / around ground-truth curve pixels
    near_px: int = 2                # "around": within this radius (px) of a ground-truth curve pixel
    skeleton_iters: int = 3         # soft-skeleton iterations (enough for curves a few pixels wide)
    depth_tau: float = 0.05         # relative depth step between neighbours that is still "smooth"
    dense_max_masks: int = 32       # (curve, view) pairs per sample that get the dense losses
    aux_loss: bool = True           # supervise every decoder layer (Mask2Former deep supervision)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> LossConfig:
        return cls(**{k: v for k, v in d.items() if k in {f.name for f in fields(cls)}})
