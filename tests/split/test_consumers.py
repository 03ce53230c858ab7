"""What the stages after the builder see in a real build: the loader, the label QA, the fitting.

The ``oracle`` split (recipes/oracle.yaml: procedural parts, 12 views at 256x256) is rendered once
per session; its ground-truth masks, depth and cameras must give back the curves they were drawn
from, and its masks must sit on real depth / normal discontinuities.
"""

from __future__ import annotations

import numpy as np
import pytest

from wireframe100k import cameras, layout
from wireframe100k.data import list_model_ids, read_model
from wireframe100k.recipe import load_recipe

from .conftest import REPO, cli

pytestmark = pytest.mark.slow


@pytest.fixture(scope="session")
def oracle_split(tmp_path_factory):
    out = tmp_path_factory.mktemp("oracle") / "split"
    cli("build", REPO / "recipes" / "oracle.yaml", "--out", out, "--threads", "2", "--no-progress")
    return out


def test_loader_round_trip_on_smoke_build(smoke_split):
    from wireframe100k.data import Wireframe100K

    ds = Wireframe100K(smoke_split, view_ids=[0, 1, 2, 3], shuffle=False)
    seen = set()
    for sample in ds:
        model = read_model(smoke_split, sample["model_id"])
        seen.add(model.model_id)
        assert sample["view_ids"].tolist() == [0, 1, 2, 3]
        ids = sample["curve_ids"].numpy()
        for v, view in enumerate(model.views):
            assert np.allclose(sample["K"][v].numpy(), view.camera.K)
            assert np.allclose(sample["w2c"][v].numpy(), view.camera.w2c, atol=1e-6)
            assert np.array_equal(sample["depth"][v, 0].numpy(), view.depth)
            assert np.array_equal(sample["fg"][v, 0].numpy() > 0, view.fg)
            assert np.allclose(sample["images"][v].numpy().transpose(1, 2, 0) * 255, view.rgb, atol=0.5)
            q, masks = layout.instance_masks(view.yx, view.ids, view.camera.height, view.camera.width)
            got = sample["curve_masks"][v].numpy()
            for qi, cid in enumerate(q):
                assert np.array_equal(got[list(ids).index(cid)], masks[qi])
            others = [i for i, cid in enumerate(ids) if cid not in set(q.tolist())]
            assert not got[others].any()
        by_id = model.curves.by_id()
        assert all(cid in by_id for cid in ids)
    assert seen == {"proc-000100", "proc-000101", "proc-000102", "proc-000103"}


def test_loader_resize_keeps_curves_on_their_masks(oracle_split):
    from wireframe100k.data import Wireframe100K

    ds = Wireframe100K(oracle_split, view_ids=[0, 5], size=(96, 128), shuffle=False)
    for sample in ds:
        model = read_model(oracle_split, sample["model_id"])
        by_id = model.curves.by_id()
        hits = total = 0
        for v in range(2):
            K, w2c = sample["K"][v].numpy(), sample["w2c"][v].numpy()
            masks = sample["curve_masks"][v].numpy()
            assert masks.shape[1:] == (96, 128)
            for qi, cid in enumerate(sample["curve_ids"].tolist()):
                ys, xs = np.nonzero(masks[qi])
                if len(ys) < 5:
                    continue
                uv, _ = cameras.project(by_id[cid].sample(0.01), K, w2c)
                # every mask pixel lies within 1.5 px of its curve's projection
                d = np.min(np.hypot(xs[:, None] - uv[None, :, 0], ys[:, None] - uv[None, :, 1]), axis=1)
                hits += int((d <= 1.5).sum())
                total += len(d)
        assert total > 200 and hits / total >= 0.97, (hits, total)


def test_label_qa_on_rendered_parts_at_256(oracle_split):
    from wireframe100k.raster.qa import qa_model, summarize

    cfg = load_recipe(REPO / "recipes" / "oracle.yaml").masks
    reports = [qa_model(read_model(oracle_split, m), cfg) for m in list_model_ids(oracle_split)]
    s = summarize(reports, cfg)
    assert s["discontinuity_share"] >= 0.95, s
    assert s["reprojection_median_rel"] < 0.005, s
    assert not s["problems"], s["problems"]


def test_oracle_fit_gives_back_the_curves(oracle_split):
    """Ground-truth masks, depth and cameras of a real build, fitted and scored (issue 8).

    The ground truth is every curve that is an instance in some view's mask: a curve that no
    camera sees cannot be fitted, and counting it would score the cameras, not the labels.
    """
    from wireframe100k.eval import evaluate
    from wireframe100k.eval.sources import visible_curve_ids
    from wireframe100k.fit import fit_model

    rows = []
    for model_id in list_model_ids(oracle_split):
        model = read_model(oracle_split, model_id)
        pred = fit_model(model, "gt")
        rows.append(evaluate(pred, model.curves, gt_ids=visible_curve_ids(model.views, 1)))
    mean = {k: float(np.mean([r[k] for r in rows])) for k in ("accuracy_mm", "completeness_mm")}
    f10 = float(np.mean([r["fscore"]["10"] for r in rows]))
    n_err = float(np.mean([r["n_curves_rel_error"] for r in rows]))
    assert f10 >= 0.95, rows
    assert mean["accuracy_mm"] < 5 and mean["completeness_mm"] < 5, mean
    assert n_err <= 0.2, [(r["n_curves_pred"], r["n_curves_gt"]) for r in rows]
