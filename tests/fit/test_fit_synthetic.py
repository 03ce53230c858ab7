"""Fit -> eval on the synthetic scene: the accuracy the oracle (GT masks, depth, cameras) must reach,
and robustness to damaged masks. Thresholds: F@10mm >= 0.95, accuracy and completeness < 5 mm,
N_curve within 20 % of GT; damaged masks lose at most 0.1 of F@10mm."""

from __future__ import annotations

import numpy as np
import pytest

from wireframe100k.eval import evaluate
from wireframe100k.fit import fit
from wireframe100k.fit.synthetic import drop_pixels, swap_ids

from .conftest import TEST_SETTINGS


def check_thresholds(r: dict) -> None:
    assert r["fscore"]["10"] >= 0.95
    assert r["accuracy_mm"] < 5.0 and r["completeness_mm"] < 5.0
    assert r["n_curves_rel_error"] <= 0.2


@pytest.mark.slow
def test_oracle_fit_meets_thresholds(scene, clean_fit):
    r = evaluate(clean_fit.document, scene.curves)
    check_thresholds(r)
    # Measured: accuracy and completeness ~1 mm, F@5mm ~0.999, every curve found.
    assert r["accuracy_mm"] < 2.0 and r["completeness_mm"] < 2.0 and r["fscore"]["5"] > 0.99
    gt = scene.curves.by_id()
    doc = clean_fit.document
    assert sorted(c.id for c in doc.curves) == sorted(gt)
    # Types chosen by BIC (GT masks carry no class) match the truth, circles stay circles.
    assert {c.id: c.type for c in doc.curves} == {i: c.type for i, c in gt.items()}
    fitted = doc.by_id()
    assert fitted[20].is_circle and fitted[20].closed and abs(fitted[20].a - 0.15) < 2e-3
    assert not fitted[21].closed and abs((fitted[21].t1 - fitted[21].t0) - np.pi) < 0.1
    # Snapping: the three edges meeting at each box corner share one endpoint.
    ends = np.concatenate([fitted[i].endpoints() for i in range(12)])
    assert len(np.unique(ends.round(9), axis=0)) == 8
    assert doc.normalization == scene.curves.normalization and doc.source["masks"] == "gt"
    assert set(clean_fit.timings) == {"lift", "init", "refine", "total"}


@pytest.mark.slow
def test_refinement_improves_on_initialisation(scene, clean_fit):
    init = fit(scene, "gt", TEST_SETTINGS.with_(iterations=0, snap_final=False))
    r0, r1 = evaluate(init.document, scene.curves), evaluate(clean_fit.document, scene.curves)
    assert r1["accuracy_mm"] < r0["accuracy_mm"] and r1["completeness_mm"] < r0["completeness_mm"]
    # Manhattan: the box edges come out parallel to the world axes.
    for c in clean_fit.document.curves:
        if c.type == "line":
            d = (c.p1 - c.p0) / np.linalg.norm(c.p1 - c.p0)
            assert np.abs(d).max() > np.cos(np.radians(0.2))


@pytest.mark.slow
def test_robust_to_deleted_pixels(scene, clean_fit):
    base = evaluate(clean_fit.document, scene.curves)["fscore"]["10"]
    damaged = drop_pixels(scene, 0.10, np.random.default_rng(1))
    assert sum(len(v.ids) for v in damaged.views) < 0.92 * sum(len(v.ids) for v in scene.views)
    r = evaluate(fit(damaged, "gt", TEST_SETTINGS).document, scene.curves)
    assert base - r["fscore"]["10"] <= 0.1
    check_thresholds(r)


@pytest.mark.slow
def test_robust_to_swapped_ids(scene, clean_fit):
    base = evaluate(clean_fit.document, scene.curves)["fscore"]["10"]
    damaged = swap_ids(scene, 0.05, np.random.default_rng(2))
    n_seen = sum(len(np.unique(v.ids)) for v in scene.views)
    n_wrong = sum(int(np.any(a.ids[a.ids == c] != b.ids[a.ids == c]))
                  for a, b in zip(scene.views, damaged.views) for c in np.unique(a.ids))
    assert 0.04 * n_seen <= n_wrong <= 0.06 * n_seen
    res = fit(damaged, "gt", TEST_SETTINGS)
    assert res.stats["lift"]["view_dropped"] > clean_fit.stats["lift"]["view_dropped"]
    r = evaluate(res.document, scene.curves)
    assert base - r["fscore"]["10"] <= 0.1
    check_thresholds(r)


@pytest.mark.slow
def test_fit_is_deterministic(scene):
    settings = TEST_SETTINGS.with_(iterations=20)
    a, b = fit(scene, "gt", settings).document, fit(scene, "gt", settings).document
    assert a.dumps() == b.dumps()
