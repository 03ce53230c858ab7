"""Loss building blocks against values computed by hand."""

from __future__ import annotations

import math

import pytest
import torch

from wireframe100k.model.losses import cldice, curve_depth_consistency, match, point_logits, soft_skeleton, weighted_bce


def test_weighted_bce_balances_rare_positives():
    # 1 positive, 3 negatives, p = 0.5 everywhere: beta = 3/4.
    # loss = (3/4 * ln2 + 3 * 1/4 * ln2) / 4 = 0.375 ln2
    logits = torch.zeros(4)
    targets = torch.tensor([1.0, 0.0, 0.0, 0.0])
    assert weighted_bce(logits, targets).item() == pytest.approx(0.375 * math.log(2), rel=1e-6)
    # A confident miss on the rare positive costs 3x a confident false alarm on one negative.
    miss = weighted_bce(torch.tensor([-5.0, -5, -5, -5]), targets)
    alarm = weighted_bce(torch.tensor([5.0, 5, -5, -5]), targets)
    sp = math.log1p(math.exp(5.0))  # softplus(5): BCE of a logit 5 on the wrong side
    small = math.log1p(math.exp(-5.0))
    assert miss.item() == pytest.approx((0.75 * sp + 3 * 0.25 * small) / 4, rel=1e-6)
    assert alarm.item() == pytest.approx((0.75 * small + 0.25 * sp + 2 * 0.25 * small) / 4, rel=1e-6)
    # beta given explicitly: plain BCE at beta = 0.5, times 0.5
    assert weighted_bce(logits, targets, beta=0.5).item() == pytest.approx(0.5 * math.log(2), rel=1e-6)


def bar(rows, cols, size=16):
    m = torch.zeros(size, size)
    m[rows[0]:rows[1] + 1, cols[0]:cols[1] + 1] = 1
    return m


def test_soft_skeleton_of_a_three_pixel_bar_is_its_centre_line():
    # Rows 4-6, columns 2-12: one erosion leaves row 5, columns 3-11; that line is its own skeleton.
    skel = soft_skeleton(bar((4, 6), (2, 12))[None, None], iters=3)[0, 0]
    assert torch.equal(skel, bar((5, 5), (3, 11)))


def test_cldice_on_known_skeletons():
    t = bar((4, 6), (2, 12))  # skeleton: row 5, columns 3-11 (9 px)
    p = bar((4, 6), (2, 7))   # skeleton: row 5, columns 3-6 (4 px), all inside t
    # tprec = 4/4, tsens = |skel(t) in p| / 9 = |cols 3-7| / 9 = 5/9
    # clDice = 1 - 2 * 1 * 5/9 / (1 + 5/9) = 4/14
    assert cldice(p[None], t[None], iters=3).item() == pytest.approx(4 / 14, abs=1e-5)
    assert cldice(t[None], t[None], iters=3).item() == pytest.approx(0.0, abs=1e-6)
    # per-mask average over a batch of masks and over views of one mask
    both = cldice(torch.stack([p, t]), torch.stack([t, t]), iters=3).item()
    assert both == pytest.approx(2 / 14, abs=1e-5)
    views = cldice(torch.stack([p, t])[None], torch.stack([t, t])[None], iters=3).item()
    # tprec = (4 + 9) / 13 = 1, tsens = (5 + 9) / 18 = 7/9 -> 1 - (14/9) / (16/9) = 1/8
    assert views == pytest.approx(1 / 8, abs=1e-5)


def test_curve_depth_consistency_zero_when_smooth_positive_on_a_jump():
    H, W = 8, 12
    m = torch.zeros(1, H, W)
    m[0, 3, 1:11] = 1.0  # a horizontal curve, 10 pixels
    smooth = torch.full((1, H, W), 2.0)
    smooth[0, 3, 1:11] = torch.linspace(2.0, 2.3, 10)  # ~1.6 % per pixel < tau = 5 %
    assert curve_depth_consistency(m, smooth, tau=0.05).item() == 0.0
    jump = smooth.clone()
    jump[0, 3, 1:6] = 1.0
    jump[0, 3, 6:11] = 2.0
    # 9 neighbouring pairs on the curve; one has |1 - 2| / 1.5 = 2/3 -> (2/3 - 0.05) / 9
    got = curve_depth_consistency(m, jump, tau=0.05).item()
    assert got == pytest.approx((2 / 3 - 0.05) / 9, rel=1e-5)
    # gradient pushes the mask down at the jump only
    m.requires_grad_(True)
    curve_depth_consistency(m, jump, tau=0.05).backward()
    g = m.grad[0, 3]
    assert g[5] > 0 and g[6] > 0 and torch.all(g[1:5] <= 0) and torch.all(g[7:11] <= 0)
    # pixels without depth (0) never count
    hole = jump.clone()
    hole[0, 3, 6] = 0.0
    assert curve_depth_consistency(m.detach(), hole, tau=0.05).item() == 0.0


def test_hungarian_match_recovers_a_permutation():
    g = torch.Generator().manual_seed(0)
    gt = (torch.rand(4, 200, generator=g) < 0.2).float()
    gt_cls = torch.tensor([0, 1, 2, 0])
    perm = torch.tensor([5, 2, 0, 3])  # curve k is predicted by query perm[k]
    logits = torch.full((6, 200), -6.0)
    logits[perm] = gt * 12 - 6
    cls = torch.zeros(6, 4)
    cls[perm, gt_cls] = 5.0
    qi, gi = match(cls, logits, gt_cls, gt, 2.0, 5.0, 5.0)
    assert dict(zip(gi.tolist(), qi.tolist())) == {k: int(perm[k]) for k in range(4)}
    assert match(cls, logits, gt_cls[:0], gt[:0], 2.0, 5.0, 5.0)[0].size == 0


def test_point_logits_equal_dense_logits_at_the_points():
    g = torch.Generator().manual_seed(1)
    emb = torch.randn(2, 8, 32, 64, generator=g)  # (V, E, Hp, Wp), padded width 64
    q = torch.randn(3, 8, generator=g)
    yx = torch.stack([torch.randint(0, 30, (2, 50), generator=g), torch.randint(0, 40, (2, 50), generator=g)], -1)
    dense = torch.einsum("qe,vehw->qvhw", q, emb)
    got = point_logits(q, emb, yx)
    want = dense[:, torch.arange(2)[:, None], yx[..., 0], yx[..., 1]]
    torch.testing.assert_close(got, want)
