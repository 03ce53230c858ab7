"""Logs kept: a failed model's logs (its stages' log records, with the traceback of an unexpected
error; Blender's output when it failed rendering) stay under the split's ``_logs/``, and
``status`` points at them."""

from __future__ import annotations

import json

import pytest

from .conftest import SMOKE, cli

pytestmark = pytest.mark.slow


def test_failed_models_logs_are_kept_and_status_points_at_them(tmp_path):
    src = tmp_path / "cad"
    src.mkdir()
    (src / "broken.step").write_text("this is not a STEP file\n")
    (src / "empty.step").write_bytes(b"")
    recipe = tmp_path / "r.yaml"
    recipe.write_text(SMOKE.read_text().replace(
        "source:\n  kind: procedural\n  count: 4\n  first_seed: 100\n",
        f"source:\n  kind: step_dir\n  path: {src}\n"))
    out = tmp_path / "split"
    p = cli("build", recipe, "--out", out, "--no-progress")
    assert "0 model(s) ok, 2 failed" in p.stdout
    failures = {json.loads(x)["model_id"]: json.loads(x) for x in (out / "failures.jsonl").read_text().splitlines()}
    logs = sorted(str(x.relative_to(out)) for x in (out / "_logs").rglob("*.log"))
    assert logs == ["_logs/shard-000000/broken.log", "_logs/shard-000000/empty.log"]
    text = (out / "_logs/shard-000000/broken.log").read_text()
    f = failures["broken"]
    assert text.startswith(f"model broken failed at stage source: {f['error_type']}: {f['message']}\n")
    assert "--- log records of its stages ---" in text and "Blender's output" not in text
    st = cli("status", out).stdout
    assert f"logs     2 failed model(s): {out}/_logs/shard-NNNNNN/<model>.log" in st
    assert json.loads(cli("status", out, "--json").stdout)["failed_model_logs"] == 2
    assert not list((out / "_work").glob("shard-*"))  # the work area went with the shard's record
