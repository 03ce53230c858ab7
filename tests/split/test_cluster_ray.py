"""(a) A real local Ray cluster of 2 worker processes; one is SIGKILLed mid-shard, right after its
first model is checkpointed. Ray retries the shard, which resumes from the checkpoint: the model
finished before the kill is not rendered again, and the split verifies with each model once."""

from __future__ import annotations

import json
import os
import signal
import tarfile
import threading
import time
from pathlib import Path

import pytest

from wireframe100k.recipe import load_recipe
from wireframe100k.split.builder import build_split
from wireframe100k.split.checkpoint import WORK_DIR
from wireframe100k.split.executors import RayExecutor
from wireframe100k.split.resources import TaskRequest
from wireframe100k.split.verify import verify_split

from .conftest import SMOKE

pytestmark = pytest.mark.slow


def kill_at_first_checkpoint(out: Path, killed: dict, stop: threading.Event) -> None:
    """SIGKILL the process that wrote the split's first model checkpoint, as soon as it appears."""
    while not stop.is_set():
        for meta_path in sorted((out / WORK_DIR).glob("shard-*/*.json")):
            meta = json.loads(meta_path.read_text())
            killed.update(meta, shard=meta_path.parent.name)
            os.kill(meta["pid"], signal.SIGKILL)
            return
        time.sleep(0.02)


def test_killed_ray_worker_resumes_its_shard_from_checkpoints(tmp_path):
    ray = pytest.importorskip("ray")
    recipe = load_recipe(SMOKE)
    out = tmp_path / "split"
    killed: dict = {}
    stop = threading.Event()
    ray.init(num_cpus=2, num_gpus=0, include_dashboard=False)
    try:
        watcher = threading.Thread(target=kill_at_first_checkpoint, args=(out, killed, stop), daemon=True)
        watcher.start()
        summary = build_split(recipe, SMOKE.read_text(), str(out),
                              RayExecutor(request=TaskRequest(cpus=1, mem_gb=1, gpus=0, time_min=10), workers=2,
                                          retries=2), threads=1, show_progress=False)
    finally:
        stop.set()
        ray.shutdown()
    assert killed, "no model was checkpointed"
    assert summary.shards_lost == [] and sorted(summary.shards_built) == [0, 1]
    index = int(killed["shard"].split("-")[1])
    record = json.loads((out / "_shards" / f"shard-{index:06d}.json").read_text())
    other = json.loads((out / "_shards" / f"shard-{1 - index:06d}.json").read_text())
    # renders of the killed shard: its checkpointed model once, before the kill; the retry rendered
    # only the rest (its models_resumed came from the checkpoint, not from a render)
    assert record["models_resumed"] == [killed["model_id"]]
    assert sorted(record["models"]) == [["proc-000100", "proc-000101"], ["proc-000102", "proc-000103"]][index]
    assert record["models"][killed["model_id"]]["stage_seconds"]["render"] == killed["stage_seconds"]["render"]
    assert other["models_resumed"] == [] and record["render_devices"] == ["CPU"]
    report = verify_split(str(out), qa=False)
    assert report["ok"], report
    ids = []
    for tar_path in sorted(out.glob("shard-*.tar")):
        with tarfile.open(tar_path) as tar:
            ids += sorted({m.name.split(".", 1)[0] for m in tar.getmembers()})
    assert ids == ["proc-000100", "proc-000101", "proc-000102", "proc-000103"]
    assert not list((out / WORK_DIR).glob("shard-*"))  # work areas removed once the shards are done
