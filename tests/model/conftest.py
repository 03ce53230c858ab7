"""A tiny split for the model's CLI tests: the data helper's synthetic model folders (real layout
files, masks projected from the curves) packed with ``split.shards.write_shard``."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from wireframe100k.data.synthetic import write_synthetic_model
from wireframe100k.split.shards import write_shard

N_MODELS, N_VIEWS = 2, 3


@pytest.fixture(autouse=True)
def _threads():
    """One thread: the two cores are shared by every helper's tests, and a second torch thread
    spin-waiting for a busy core made a training step ~9x slower here."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


@pytest.fixture(scope="session")
def tiny_split(tmp_path_factory):
    """{"split": folder with manifest.json and one shard, "models": {model_id: folder}}."""
    root = tmp_path_factory.mktemp("model-split")
    rng = np.random.default_rng(3)
    models = {}
    for i in range(N_MODELS):
        mid = f"syn-{i:04d}"
        models[mid] = root / "models" / mid
        write_synthetic_model(models[mid], mid, rng, n_views=N_VIEWS, width=64, height=48)
    split = root / "split"
    info = write_shard(str(split), 0, sorted(models.items()))
    (split / "manifest.json").write_text(json.dumps(
        {"schema": "wireframe100k.manifest/1", "shards": [info.to_dict()],
         "totals": {"models": N_MODELS, "shards": 1}}, indent=1))
    return {"split": split, "models": models}
