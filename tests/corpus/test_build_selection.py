"""A real build of an ABC selection (one tiny render): the selection files and the datasheet beside
the split, and ``status`` pointing at the datasheet."""

from __future__ import annotations

import json
import shutil

from tests.conftest import ABC_SAMPLE
from tests.split.conftest import cli
from wireframe100k.corpus.survey import survey_chunk, write_rows

STEP = next(ABC_SAMPLE.glob("*_step_000.step"))
STATS = next(ABC_SAMPLE.glob("*_stats_000.yml"))


def test_build_writes_selection_and_datasheet(tmp_path):
    root = tmp_path / "abc"
    model = root / "abc_0001" / "00000050"
    model.mkdir(parents=True)
    shutil.copy(STEP, model)
    (model / STATS.name).write_text(STATS.read_text().replace("'#parts': 3", "'#parts': 1"))
    multi = root / "abc_0001" / "00010009"  # the fixture's own stat file says 3 parts: rejected by select.parts
    multi.mkdir()
    (multi / "00010009_00cc_stats_000.yml").write_text(STATS.read_text())
    (multi / "00010009_00cc_step_000.step").write_bytes(STEP.read_bytes())
    (tmp_path / "survey").mkdir()
    write_rows(survey_chunk(root / "abc_0001"), tmp_path / "survey" / "chunk-abc_0001.parquet")
    recipe = tmp_path / "r.yaml"
    recipe.write_text(f"""name: abc-selection
seed: 4
source:
  kind: abc
  path: {root}
  chunks: [abc_0001]
  select: {{survey: {tmp_path / 'survey'}, parts: [1, 1], count: 1, dedupe: {{against: null}}}}
views: {{count: 1, width: 32, height: 32}}
render: {{samples: 1, adaptive_threshold: 0.0, max_bounces: 0}}
masks: {{width_px: 1.0, min_visible_px: 1}}
""")
    out = tmp_path / "split"
    cli("build", recipe, "--out", out, "--threads", "1", "--no-progress")
    summary = json.loads((out / "selection.json").read_text())
    assert summary["counts"] == {"selected": 1, "parts": 1} and summary["candidates"] == 2
    assert (out / "selection_ids.txt").read_text() == "00000050 000\n"
    assert (out / "selection.tsv").read_text().splitlines()[1:] == [
        "00000050\tabc_0001\t000\tselected\t", "00010009\tabc_0001\t000\tparts\t"]
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["totals"]["models"] == 1 and manifest["shards"][0]["model_ids"] == ["00000050"]
    sheet = (out / "README.md").read_text()
    assert sheet.startswith("# abc-selection: a Wireframe-100K split")
    assert "| models built | 1 |" in sheet and "| views | 1 |" in sheet
    assert "| line | 52 |" in sheet and "| circle | 47 |" in sheet and "| bspline | 7 |" in sheet
    assert "| selected | 1 |" in sheet and "| parts | 1 |" in sheet
    assert "Onshape Terms of Use 1.g.ii" in sheet and "CC0 1.0" in sheet
    assert manifest["recipe_hash"] in sheet
    status = cli("status", out).stdout
    assert f"  datasheet {out}/README.md" in status.splitlines()
