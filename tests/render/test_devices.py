"""Render devices, on a machine without a GPU (this one): the real Blender finds no CUDA or OptiX
device, so ``gpu`` fails clearly, ``auto`` and ``cpu`` render on the CPU, the device is recorded,
and each local worker is shown only its own GPUs. The failed models' logs are kept (``_logs/``)."""

from __future__ import annotations

import json

import pytest
import trimesh

from wireframe100k.errors import RenderError
from wireframe100k.render import RenderWorker
from wireframe100k.scene import sample_scene

from .conftest import tiny_recipe

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def scene(box_ply):
    recipe = tiny_recipe(views={"count": 1, "width": 32, "height": 32})
    return recipe, sample_scene(recipe, "box", trimesh.load(box_ply).bounds)


def test_auto_renders_on_the_cpu_and_records_it(scene, box_ply, tmp_path):
    recipe, sc = scene
    with RenderWorker(recipe.render, threads=1, device="auto") as w:
        out = w.render(box_ply, sc, tmp_path / "auto")
    if out["device"] != "CPU":
        pytest.skip(f"this machine has a GPU ({out['device']}): the no-GPU path cannot be shown")
    assert w.devices == {"CPU"} and [h["device"] for h in w.history] == ["CPU"]
    assert (tmp_path / "auto" / "v000.rgb.png").is_file()


def test_gpu_without_one_fails_clearly_once_per_worker(scene, box_ply, tmp_path, monkeypatch):
    recipe, sc = scene
    monkeypatch.setenv("CUDA_VISIBLE_DEVICES", "7")  # what a worker given GPU 7 sees
    # the recipe says cpu; the executor's GPU request (device="gpu") wins
    with RenderWorker(recipe.render.model_copy(update={"device": "cpu"}), threads=1, device="gpu") as w:
        with pytest.raises(RenderError) as e:
            w.render(box_ply, sc, tmp_path / "gpu")
        msg = str(e.value)
        if "finds no GPU" not in msg:
            pytest.skip(f"this machine renders on a GPU: {msg}")
        assert msg.startswith("[render]") and "CUDA_VISIBLE_DEVICES='7'" in msg and "--gpus 0" in msg
        assert "backends in this Blender" in msg
        with pytest.raises(RenderError, match="finds no GPU"):
            w.render(box_ply, sc, tmp_path / "gpu2")
        assert w.children_started == 1  # a missing device is not worth a fresh Blender per model
    assert not (tmp_path / "gpu").exists()  # refused before anything is written


def test_local_workers_see_only_their_own_gpu_and_record_the_failure(tmp_path, monkeypatch):
    from tests.split.conftest import SMOKE, cli

    monkeypatch.setenv("CUDA_VISIBLE_DEVICES", "3,5")
    out = tmp_path / "split"
    p = cli("build", SMOKE, "--out", out, "--workers", "2", "--threads", "1", "--gpus", "1", "--no-progress")
    assert "0 model(s) ok, 4 failed" in p.stdout
    failures = [json.loads(line) for line in (out / "failures.jsonl").read_text().splitlines()]
    assert len(failures) == 4 and {f["stage"] for f in failures} == {"render"}
    seen = set()
    for f in failures:
        assert "finds no GPU" in f["message"], f
        seen |= {g for g in ("'3'", "'5'") if f"CUDA_VISIBLE_DEVICES={g}" in f["message"]}
        assert "'3,5'" not in f["message"]  # a worker never sees the other's GPU
    assert seen <= {"'3'", "'5'"} and seen
    # each failed model's logs are kept under the split, and status points at them
    logs = sorted(str(x.relative_to(out)) for x in (out / "_logs").rglob("*.log"))
    assert logs == [f"_logs/shard-00000{i // 2}/proc-00010{i}.log" for i in range(4)]
    by_id = {f["model_id"]: f for f in failures}
    text = (out / "_logs/shard-000000/proc-000100.log").read_text()
    f = by_id["proc-000100"]
    assert text.startswith(f"model proc-000100 failed at stage render: {f['error_type']}: {f['message']}\n")
    assert "--- log records of its stages ---" in text
    st = cli("status", out).stdout
    assert f"logs     4 failed model(s): {out}/_logs/shard-NNNNNN/<model>.log" in st
    assert json.loads(cli("status", out, "--json").stdout)["failed_model_logs"] == 4
    assert not list((out / "_work").glob("shard-*"))  # the work areas went with the shards' records
