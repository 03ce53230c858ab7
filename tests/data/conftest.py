"""A small split built for the loader tests: synthetic model folders written with the layout
writers (masks are real projections of the curves), packed with ``split.shards.write_shard``,
and a ``manifest.json``."""

from __future__ import annotations

import json

import numpy as np
import pytest

from wireframe100k.data.synthetic import write_synthetic_model
from wireframe100k.split.shards import write_shard

N_MODELS, N_VIEWS, PER_SHARD = 10, 5, 2
H, W = 48, 64


def model_id(i: int) -> str:
    return f"syn-{i:04d}"


@pytest.fixture(scope="session")
def built(tmp_path_factory):
    """{"models": {model_id: folder}, "split": split folder, "docs": {model_id: CurvesDocument},
    "ids": sorted model ids, "n_views", "per_shard", "size": (H, W)}."""
    root = tmp_path_factory.mktemp("wf100k")
    rng = np.random.default_rng(7)
    models, docs = {}, {}
    for i in range(N_MODELS):
        d = root / "models" / model_id(i)
        docs[model_id(i)] = write_synthetic_model(d, model_id(i), rng, n_views=N_VIEWS, width=W, height=H)
        models[model_id(i)] = d
    split = root / "split"
    ids = sorted(models)
    infos = [write_shard(str(split), k, [(m, models[m]) for m in ids[j:j + PER_SHARD]])
             for k, j in enumerate(range(0, len(ids), PER_SHARD))]
    (split / "manifest.json").write_text(json.dumps(
        {"schema": "wireframe100k.manifest/1", "shards": [s.to_dict() for s in infos],
         "totals": {"models": len(ids), "shards": len(infos)}}, indent=1))
    return {"models": models, "split": split, "docs": docs, "root": root, "ids": ids,
            "n_views": N_VIEWS, "per_shard": PER_SHARD, "size": (H, W)}
