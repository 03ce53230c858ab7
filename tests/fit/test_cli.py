"""``wireframe100k fit`` on a model folder (GT masks, or a prediction folder), then ``eval``."""

from __future__ import annotations

import json

import numpy as np
import pytest

from wireframe100k import layout
from wireframe100k.cli import main

from .conftest import write_model_folder


@pytest.fixture(scope="module")
def model_dir(scene, tmp_path_factory):
    d = tmp_path_factory.mktemp("fitcli") / scene.model_id
    write_model_folder(scene, d)
    return d


def write_predictions(scene, pred_dir, views, low_score_id=None):
    """The GT masks of ``views`` as a model's predictions (ids remapped to query indices), with the
    GT classes; ``low_score_id`` gets score 0.1."""
    gt = scene.curves.by_id()
    query = {cid: q for q, cid in enumerate(sorted(gt))}
    d = pred_dir / scene.model_id
    d.mkdir(parents=True)
    for v in scene.views:
        if v.index in views:
            q = np.array([query[int(i)] for i in v.ids], dtype=np.uint16)
            layout.write_curve_pixels(d / layout.view_name(v.index, "curves.npz"), v.yx, q)
    layout.write_json(d / "instances.json", {"instances": [
        {"id": q, "class": gt[cid].type, "score": 0.1 if cid == low_score_id else 0.9}
        for cid, q in query.items()]})
    return query


@pytest.mark.slow
def test_fit_from_predictions_then_eval(scene, model_dir, tmp_path, capsys):
    views = list(range(0, 12, 2)) + [11]  # 7 of the 12 views
    query = write_predictions(scene, tmp_path / "pred", views, low_score_id=21)
    out, stats = tmp_path / "fit.json", tmp_path / "stats.json"
    rc = main(["fit", str(model_dir), "--masks", str(tmp_path / "pred"), "--out", str(out),
               "--iterations", "150", "--set", "min_score=0.5", "--stats", str(stats)])
    assert rc == 0, capsys.readouterr().err
    assert "curves" in capsys.readouterr().out
    doc = json.loads(out.read_text())
    assert doc["source"]["views"] == views and doc["source"]["masks"] == str(tmp_path / "pred")
    ids = sorted(c["id"] for c in doc["curves"])
    assert ids == sorted(q for cid, q in query.items() if cid != 21)  # the low-score one is not fitted
    types = {c["id"]: c["type"] for c in doc["curves"]}
    assert all(types[query[cid]] == c.type for cid, c in scene.curves.by_id().items() if cid != 21)
    s = json.loads(stats.read_text())
    assert set(s["timings_s"]) == {"lift", "init", "refine", "total"} and s["settings"]["min_score"] == 0.5
    # Query ids are not GT ids, but eval matches point sets, not ids.
    scores = tmp_path / "scores.json"
    assert main(["eval", str(out), str(model_dir / "curves.json"), "--json", str(scores)]) == 0
    r = json.loads(scores.read_text())["models"][0]
    assert r["n_curves_pred"] == 14 and r["n_curves_gt"] == 15
    assert r["accuracy_mm"] < 5 and r["fscore"]["10"] > 0.9  # one semicircle left out on purpose


@pytest.mark.slow
def test_fit_gt_masks_of_chosen_views(scene, model_dir, tmp_path):
    out = tmp_path / "fit.json"
    assert main(["fit", str(model_dir), "--model", scene.model_id, "--views", "0,3,6,9",
                 "--out", str(out), "--iterations", "100"]) == 0
    doc = json.loads(out.read_text())
    assert doc["source"] == {"kind": "fit", "masks": "gt", "views": [0, 3, 6, 9]}
    assert main(["eval", str(out), str(model_dir)]) == 0  # GT as a model folder


def test_bad_inputs_are_one_line_errors(scene, model_dir, tmp_path, capsys):
    pred = tmp_path / "pred" / scene.model_id
    pred.mkdir(parents=True)
    layout.write_curve_pixels(pred / "v000.curves.npz", np.zeros((0, 2)), np.zeros(0))
    out = str(tmp_path / "o.json")
    cases = [
        (["--masks", str(tmp_path / "pred")], "instances.json: missing"),
        (["--masks", str(tmp_path / "nope")], "no predictions for model"),
        (["--set", "w_nothing=1"], "expected KEY=VALUE"),
        (["--set", "iterations=many"], "iterations expects int"),
    ]
    for extra, message in cases:
        assert main(["fit", str(model_dir), "--out", out, *extra]) == 2
        err = capsys.readouterr().err
        assert err.startswith("error: [fit]") and message in err, err
    (pred / "instances.json").write_text('{"instances": [{"id": 0, "class": "spline"}]}')
    assert main(["fit", str(model_dir), "--out", out, "--masks", str(tmp_path / "pred")]) == 2
    assert "unknown class 'spline'" in capsys.readouterr().err
    assert not (tmp_path / "o.json").exists()


@pytest.mark.slow
def test_eval_against_a_split_and_only_visible_curves(scene, model_dir, tmp_path):
    """GT as a packed split (shard + manifest), and GT curves restricted to those the masks show."""
    from wireframe100k.split.shards import write_shard

    split = tmp_path / "split"
    info = write_shard(str(split), 0, [(scene.model_id, model_dir)])
    layout.write_json(split / "manifest.json", {"schema": "wireframe100k.manifest/1",
                                               "shards": [info.to_dict()], "totals": {"models": 1}})
    out = tmp_path / "fit.json"
    assert main(["fit", str(split), "--out", str(out), "--iterations", "100"]) == 0
    total = {}
    for v in scene.views:
        for cid, n in v.visible.items():
            total[cid] = total.get(cid, 0) + n
    cut = sorted(total.values())[2]  # the two least seen curves fall below it
    for gt in (split, model_dir):
        scores = tmp_path / "scores.json"
        assert main(["eval", str(out), str(gt), "--min-visible-px", str(cut), "--json", str(scores)]) == 0
        r = json.loads(scores.read_text())["models"][0]
        assert r["n_curves_gt_left_out"] == 2 and r["n_curves_gt"] == 13
