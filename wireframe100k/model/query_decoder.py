"""Mask2Former-style query decoder over the tokens of ALL views of a sample at once.

Each of the Q learned queries cross-attends to the concatenated tokens of every view (one scale
per layer, round-robin 32, 16, 8), so a query is one 3D curve and its mask embedding is the same
for every view: its mask in view v is the dot product with view v's per-pixel embeddings.

Curve-aware attention: the first ``full_attn_layers`` layers use full cross-attention; after that
a query attends only where the previous layer predicted its curve, the predicted masks (stride 4)
dilated by ``mask_dilation`` cells and max-pooled to the layer's scale (a 1-3 px curve would
otherwise vanish at stride 8-32). A query whose mask is empty everywhere attends everywhere.
Padded views are never attended to.

Shapes: ``memory`` [(B, V, D, h, w)] coarse to fine; ``mask_lo`` (B, V, E, H/4, W/4);
``view_valid`` (B, V) bool. Each layer's prediction: class logits (B, Q, 4) and mask embeddings
(B, Q, E).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from .config import NUM_CLASSES
from .encoder import sine_position


def attention_mask(mask_embed: Tensor, mask_lo: Tensor, size, dilation: int, view_valid: Tensor) -> Tensor:
    """Blocked positions (B, Q, V*h*w) bool, True = not attended, from predicted masks."""
    B, V, E, h4, w4 = mask_lo.shape
    Q = mask_embed.shape[1]
    logits = torch.einsum("bqe,bvehw->bqvhw", mask_embed, mask_lo).reshape(B * Q * V, 1, h4, w4)
    if dilation > 0:
        logits = F.max_pool2d(logits, 2 * dilation + 1, 1, dilation)
    h, w = size
    if (h, w) != (h4, w4):
        logits = F.adaptive_max_pool2d(logits, (h, w))
    blocked = (logits < 0).reshape(B, Q, V, h * w)
    blocked = blocked | (~view_valid)[:, None, :, None]
    blocked = blocked.reshape(B, Q, V * h * w)
    everywhere = blocked.all(-1, keepdim=True)
    allowed_views = (~view_valid)[:, None, :, None].expand(B, 1, V, h * w).reshape(B, 1, V * h * w)
    return torch.where(everywhere, allowed_views.expand_as(blocked), blocked)


class DecoderLayer(nn.Module):
    """Cross-attention, self-attention, FFN; post-norm as in Mask2Former."""

    def __init__(self, dim: int, heads: int, ffn: int):
        super().__init__()
        self.cross = nn.MultiheadAttention(dim, heads, batch_first=True)
        self.self_attn = nn.MultiheadAttention(dim, heads, batch_first=True)
        self.ffn = nn.Sequential(nn.Linear(dim, ffn), nn.ReLU(inplace=True), nn.Linear(ffn, dim))
        self.norms = nn.ModuleList(nn.LayerNorm(dim) for _ in range(3))

    def forward(self, q, qpos, mem, mpos, blocked):
        heads = self.cross.num_heads
        m = blocked.repeat_interleave(heads, 0)
        q = self.norms[0](q + self.cross(q + qpos, mem + mpos, mem, attn_mask=m, need_weights=False)[0])
        q = self.norms[1](q + self.self_attn(q + qpos, q + qpos, q, need_weights=False)[0])
        return self.norms[2](q + self.ffn(q))


class QueryDecoder(nn.Module):
    def __init__(self, dim: int = 64, mask_dim: int = 64, heads: int = 4, ffn: int = 256, layers: int = 6,
                 queries: int = 64, full_attn_layers: int = 2, mask_dilation: int = 1):
        super().__init__()
        self.full_attn_layers, self.mask_dilation = full_attn_layers, mask_dilation
        self.query_feat = nn.Embedding(queries, dim)
        self.query_pos = nn.Embedding(queries, dim)
        self.level_embed = nn.Embedding(3, dim)
        self.layers = nn.ModuleList(DecoderLayer(dim, heads, ffn) for _ in range(layers))
        self.norm = nn.LayerNorm(dim)
        self.class_head = nn.Linear(dim, NUM_CLASSES)
        self.mask_head = nn.Sequential(nn.Linear(dim, dim), nn.ReLU(inplace=True), nn.Linear(dim, dim),
                                       nn.ReLU(inplace=True), nn.Linear(dim, mask_dim))

    def predict(self, q: Tensor):
        q = self.norm(q)
        return self.class_head(q), self.mask_head(q)

    def forward(self, memory, mask_lo: Tensor, view_valid: Tensor) -> list:
        """Predictions after every layer: [(class_logits (B, Q, 4), mask_embed (B, Q, E))]."""
        B, V = view_valid.shape
        mems, mposes, sizes = [], [], []
        for lvl, m in enumerate(memory):
            D, h, w = m.shape[2:]
            mems.append(m.permute(0, 1, 3, 4, 2).reshape(B, V * h * w, D))
            pos = sine_position(h, w, D, m.device).repeat(V, 1) + self.level_embed.weight[lvl]
            mposes.append(pos[None])
            sizes.append((h, w))
        q = self.query_feat.weight[None].expand(B, -1, -1)
        qpos = self.query_pos.weight[None].expand(B, -1, -1)
        preds = []
        embed = None
        for i, layer in enumerate(self.layers):
            lvl = i % len(memory)
            h, w = sizes[lvl]
            if i < self.full_attn_layers or embed is None:
                blocked = (~view_valid)[:, None, :, None].expand(B, q.shape[1], V, h * w).reshape(B, q.shape[1], -1)
            else:
                with torch.no_grad():
                    blocked = attention_mask(embed.detach(), mask_lo.detach(), (h, w), self.mask_dilation, view_valid)
            q = layer(q, qpos, mems[lvl], mposes[lvl], blocked)
            logits, embed = self.predict(q)
            preds.append((logits, embed))
        return preds
