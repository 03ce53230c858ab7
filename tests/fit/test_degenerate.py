"""``fit`` never ends in a traceback: instances it cannot fit (no points left after filtering, a
single pixel, collinear pixels labelled as an ellipse) are reported and skipped, the others fitted."""

from __future__ import annotations

import numpy as np
import pytest

from wireframe100k.cli import main
from wireframe100k.fit import FitSettings, fit
from wireframe100k.fit.fit import Predictions
from wireframe100k.fit.init import candidates, order_points

from .conftest import write_model_folder

UNIT = 3e-3


@pytest.mark.parametrize("cls", [None, "line", "ellipse", "bezier"])
def test_candidates_of_degenerate_points_are_none(cls):
    rng = np.random.default_rng(0)
    s = FitSettings()
    isolated = np.array([[0.05 * i, 0.0, 0.0] for i in range(12)])  # all dropped as sparse outliers
    for P in (np.zeros((0, 3)), np.array([[0.1, 0.2, 0.3]]), np.repeat([[0.1, 0.2, 0.3]], 20, axis=0)):
        assert candidates(P, UNIT, s, rng, cls) == []
    got = candidates(isolated, UNIT, s, rng, cls)
    assert [c.kind for c in got] == ([] if cls in ("ellipse", "bezier") else ["line"])
    collinear = np.stack([np.linspace(0, 0.3, 100), np.zeros(100), np.zeros(100)], axis=1)
    assert candidates(collinear, UNIT, s, rng, "ellipse") == []
    assert order_points(np.zeros((0, 3))).shape == (0,) and order_points(isolated[:1]).tolist() == [0.0]


def _degenerate_predictions(scene):
    """The scene's GT masks, plus: id 900 a single pixel in one view; id 901 the pixels of a GT
    line labelled 'ellipse'; id 902 single pixels scattered over the views (no two views agree:
    nothing is left after lifting) labelled 'bezier'."""
    line_id = next(c.id for c in scene.curves.curves if c.type == "line")
    views = {}
    for k, v in enumerate(scene.views):
        yx, ids = np.asarray(v.yx).astype(np.int64), np.asarray(v.ids).astype(np.int64)
        obj = np.argwhere(v.fg)
        extra_yx = [yx[ids == line_id], obj[[(37 * k) % len(obj)]]]
        extra_ids = [np.full((ids == line_id).sum(), 901), [902]]
        if k == 0:
            extra_yx.append(obj[[len(obj) // 2]])
            extra_ids.append([900])
        views[v.index] = (np.concatenate([yx] + extra_yx), np.concatenate([ids] + [np.asarray(e) for e in extra_ids]))
    return Predictions(views=views, classes={901: "ellipse", 902: "bezier"})


@pytest.mark.slow
def test_fit_reports_and_skips_what_it_cannot_fit(scene):
    result = fit(scene, _degenerate_predictions(scene), FitSettings(iterations=30))
    skipped = {k["id"]: k["reason"] for k in result.stats["skipped"]}
    assert set(skipped) == {900, 902}
    assert skipped[900].startswith("1 lifted points (min_points") and skipped[902].startswith("0 lifted")
    fitted = {c.id: c for c in result.document.curves}
    assert set(fitted) == {c.id for c in scene.curves.curves} | {901}  # every real curve still fitted
    # the straight band labelled 'ellipse' becomes a wide arc along the line, not an error
    line = next(c for c in scene.curves.curves if c.type == "line")
    assert fitted[901].type == "ellipse"
    gap = np.linalg.norm(np.cross(fitted[901].sample(1e-3) - line.p0, line.p1 - line.p0), axis=1)
    assert gap.max() / np.linalg.norm(line.p1 - line.p0) < 0.01
    assert fit(scene, "gt", FitSettings(iterations=0)).stats["skipped"] == []


@pytest.mark.slow
def test_fit_cli_prints_the_skipped_instances(scene, tmp_path, capsys):
    from wireframe100k import layout

    d = tmp_path / scene.model_id
    write_model_folder(scene, d)
    pred = _degenerate_predictions(scene)
    p = tmp_path / "pred" / scene.model_id
    p.mkdir(parents=True)
    for index, (yx, ids) in pred.views.items():
        layout.write_curve_pixels(p / layout.view_name(index, "curves.npz"), yx, ids)
    classes = {int(i): "line" for i in np.unique(np.concatenate([v[1] for v in pred.views.values()]))}
    classes.update({901: "ellipse", 902: "bezier"})
    for c in scene.curves.curves:
        classes[c.id] = c.type
    layout.write_json(p / "instances.json", {"instances": [{"id": i, "class": c, "score": 1.0}
                                                           for i, c in sorted(classes.items())]})
    rc = main(["fit", str(d), "--masks", str(tmp_path / "pred"), "--out", str(tmp_path / "fit.json"),
               "--iterations", "10"])
    out = capsys.readouterr().out
    assert rc == 0 and "2 instance(s) not fitted: id 900: 1 lifted points" in out
