"""Evaluation metrics on exact curve sets: the numbers the benchmark tables are made of."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from wireframe100k.cli import main
from wireframe100k.curves import CurvesDocument, Line
from wireframe100k.eval import EvalSettings, eval_frame, evaluate, point_metrics, sample, select_curves, umeyama


def moved(doc: CurvesDocument, scale=1.0, R=None, t=(0, 0, 0)) -> CurvesDocument:
    return CurvesDocument(model_id=doc.model_id, curves=[c.transformed(scale, R, t) for c in doc.curves])


def test_eval_frame_is_unit_cube_centred(part_doc):
    s, t = eval_frame(part_doc)
    pts = sample([c.transformed(s, None, t) for c in part_doc.curves], 1e-3)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    assert (hi - lo).max() == pytest.approx(1.0, abs=1e-9)
    np.testing.assert_allclose((lo + hi) / 2, 0.5, atol=1e-9)


def test_identical_sets_score_one_and_zero_distance(part_doc):
    r = evaluate(part_doc, part_doc)
    assert r["accuracy_mm"] == 0.0 and r["completeness_mm"] == 0.0
    assert all(v == 1.0 for k in ("precision", "recall", "fscore") for v in r[k].values())
    assert r["n_curves_gt"] == 14  # the seam line is not sharp: not evaluated
    assert r["n_curves_pred"] == 14 and r["n_curves_rel_error"] == 0.0


def test_shift_of_15mm_passes_at_20_and_fails_at_10(part_doc):
    # The GT box's largest side is 1 m, so 15 mm in the world is 15 mm of the evaluation frame.
    shift = 0.015 * np.ones(3) / np.sqrt(3)
    r = evaluate(moved(part_doc, t=shift), part_doc)
    assert r["fscore"]["20"] == 1.0 and r["fscore"]["30"] == 1.0
    assert r["fscore"]["10"] < 0.5 and r["fscore"]["5"] < 0.1
    assert 9.0 < r["accuracy_mm"] <= 15.0 and 9.0 < r["completeness_mm"] <= 15.0


def test_similarity_moved_set_scores_one_only_after_alignment(part_doc, rng):
    R = Rotation.random(random_state=rng.integers(1 << 31)).as_matrix()
    pred = moved(part_doc, scale=float(rng.uniform(0.5, 2.0)), R=R, t=rng.uniform(-1, 1, 3))
    before = evaluate(pred, part_doc)
    after = evaluate(pred, part_doc, EvalSettings(align="umeyama"))
    assert before["fscore"]["30"] < 0.3
    assert after["fscore"]["5"] == 1.0
    assert after["accuracy_mm"] < 0.5 and after["completeness_mm"] < 0.5
    assert after["alignment"] is not None and before["alignment"] is None


def test_umeyama_recovers_a_similarity_exactly(rng):
    src = rng.normal(size=(50, 3))
    R = Rotation.random(random_state=7).as_matrix()
    dst = 1.7 * src @ R.T + [0.3, -2.0, 5.0]
    s, R_hat, t = umeyama(src, dst)
    assert s == pytest.approx(1.7)
    np.testing.assert_allclose(R_hat, R, atol=1e-9)
    np.testing.assert_allclose(t, [0.3, -2.0, 5.0], atol=1e-9)
    # A mirrored target still gets a proper rotation.
    assert np.linalg.det(umeyama(src, src * [1, 1, -1])[1]) == pytest.approx(1.0)


def test_alignment_is_robust_to_a_partial_prediction(part_doc):
    """Half the box edges missing: ICP must still put the rest where they belong."""
    keep = CurvesDocument(model_id="part", curves=[c for c in part_doc.curves if c.id % 2 == 0 or c.id >= 20])
    R = Rotation.from_euler("xyz", [20, -35, 70], degrees=True).as_matrix()
    r = evaluate(moved(keep, 0.8, R, [0.2, 0.1, -0.3]), part_doc, EvalSettings(align="umeyama"))
    assert r["precision"]["5"] == 1.0
    assert 0.3 < r["recall"]["5"] < 0.9


def test_empty_prediction_gives_recall_zero(part_doc):
    empty = CurvesDocument(model_id="part", curves=[])
    for align in ("none", "umeyama"):
        r = evaluate(empty, part_doc, EvalSettings(align=align))
        assert r["recall"]["10"] == 0.0 and r["fscore"]["10"] == 0.0 and r["precision"]["10"] == 0.0
        assert r["accuracy_mm"] is None and r["completeness_mm"] is None
        assert r["n_curves_pred"] == 0 and r["n_curves_rel_error"] == 1.0


def test_point_metrics_counts_strictly_below_threshold():
    gt = np.zeros((1, 3))
    pred = np.array([[0.004, 0, 0], [0.006, 0, 0]])
    m = point_metrics(pred, gt, (5.0,))
    assert m["precision"]["5"] == 0.5 and m["recall"]["5"] == 1.0
    assert m["fscore"]["5"] == pytest.approx(2 / 3)
    assert m["accuracy_mm"] == pytest.approx(5.0) and m["completeness_mm"] == pytest.approx(4.0)


def test_curve_selection(part_doc):
    assert len(select_curves(part_doc, "sharp")) == 14
    assert len(select_curves(part_doc, "non_seam")) == 14
    assert len(select_curves(part_doc, "all")) == 15


def test_cli_table_and_json_over_folders(part_doc, tmp_path, capsys):
    gt_dir, pred_dir = tmp_path / "gt", tmp_path / "pred"
    for i in range(3):
        doc = CurvesDocument(model_id=f"m{i}", curves=part_doc.curves)
        (gt_dir / doc.model_id).mkdir(parents=True)
        doc.save(gt_dir / doc.model_id / "curves.json")
        (gt_dir / doc.model_id / "scene.json").write_text("{}")  # a model folder, not a curves file
        if i < 2:  # m2 has no prediction
            pred_dir.mkdir(exist_ok=True)
            shifted = moved(doc, t=(0, 0, 0.015 * i))
            shifted.save(pred_dir / f"{doc.model_id}.json")
    out = tmp_path / "scores.json"
    assert main(["eval", str(pred_dir), str(gt_dir), "--json", str(out)]) == 0
    text = capsys.readouterr()
    assert "mean" in text.out and "m2" in text.err
    res = json.loads(out.read_text())
    assert [r["model_id"] for r in res["models"]] == ["m0", "m1"] and res["missing"] == ["m2"]
    assert res["models"][0]["fscore"]["5"] == 1.0
    assert res["mean"]["fscore"]["5"] == pytest.approx((1.0 + res["models"][1]["fscore"]["5"]) / 2)
    assert main(["eval", str(pred_dir), str(gt_dir), "--missing-as-empty", "--json", str(out)]) == 0
    res = json.loads(out.read_text())
    assert res["models"][2]["recall"]["10"] == 0.0 and res["mean"]["n_models_defined"]["accuracy_mm"] == 2


def test_cli_bad_input_is_one_line_error(tmp_path, capsys, part_doc):
    bad = tmp_path / "bad.json"
    bad.write_text('{"schema": "wireframe100k.curves/1", "model_id": "x", "curves": [{"id": 0, "type": "line"}]}')
    part_doc.save(tmp_path / "gt.json")
    assert main(["eval", str(bad), str(tmp_path / "gt.json")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: [eval]") and "bad.json" in err and "p0" in err
    assert main(["eval", str(tmp_path / "nope.json"), str(tmp_path / "gt.json")]) == 2


def test_single_segment_gt(tmp_path):
    gt = CurvesDocument(model_id="seg", curves=[Line(id=0, p0=[0, 0, 0], p1=[1, 0, 0])])
    r = evaluate(gt, gt, EvalSettings(align="umeyama"))  # a collinear set: alignment must not break it
    assert r["fscore"]["5"] == 1.0
