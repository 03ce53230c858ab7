"""The model can learn: trained on the views of one model, it reproduces that model's curves."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from wireframe100k.data import collate
from wireframe100k.model.config import LossConfig, ModelConfig
from wireframe100k.model.losses import CurveCriterion
from wireframe100k.model.metrics import matched_metrics
from wireframe100k.model.network import build_model
from wireframe100k.model.synthetic import synthetic_sample

STEPS = 200


@pytest.mark.slow
def test_overfits_one_model():
    batch = collate([synthetic_sample(np.random.default_rng(11), n_views=4, size=64, n_curves=4, width_px=2)])
    assert batch["curve_types"].tolist() == [[0, 1, 2, 0]]
    cfg = ModelConfig(encoder_channels=(16, 32, 48, 64), hidden_dim=32, mask_dim=32, ffn_dim=64, dec_layers=4,
                      queries=8, heads=4)
    model = build_model(cfg, seed=0)
    crit = CurveCriterion(LossConfig(points_per_view=1024))
    gen = torch.Generator().manual_seed(0)
    opt = torch.optim.AdamW(model.parameters(), lr=1e-3, weight_decay=1e-4)

    def evaluate():
        model.eval()
        with torch.no_grad():
            out = model(batch["images"], batch["depth"], batch["view_valid"])
            m = matched_metrics(model, out, batch)
        model.train()
        return m

    before = evaluate()
    losses = []
    for _ in range(STEPS):
        out = model(batch["images"], batch["depth"], batch["view_valid"])
        loss, terms = crit(model, out, batch, gen)
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        opt.step()
        losses.append(terms["loss"])
    after = evaluate()
    assert before["mask_iou"] < 0.2
    assert after["mask_iou"] > 0.5, after
    assert after["class_acc"] > 0.9, after
    assert np.mean(losses[-10:]) < 0.1 * np.mean(losses[:10])
