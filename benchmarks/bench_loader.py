"""Loader throughput: views/s of ``Wireframe100K`` through a DataLoader with 1 and 2 worker
processes, beside the ceiling: decoding the same files with OpenCV (PNG) and OpenEXR alone in a
plain loop on one core. Prints one JSON object.

    .venv/bin/python benchmarks/bench_loader.py                 # synthetic 512x512 build
    .venv/bin/python benchmarks/bench_loader.py --data out/demo # a real split folder

Without ``--data`` the build is synthetic (``wireframe100k.data.synthetic`` model folders packed
into shards with ``build.shards.write_shard``): same files and codecs as a real build, but the
images are analytic, so their PNG sizes differ from renders; the output says so.
Goals: >= 100 views/s per core and >= 80 % of the ceiling.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import tarfile
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np


def make_build(out: Path, models: int, views: int, size: int, per_shard: int) -> dict:
    from wireframe100k.build.shards import write_shard
    from wireframe100k.data.synthetic import write_synthetic_model

    rng = np.random.default_rng(0)
    ids = [f"syn-{i:04d}" for i in range(models)]
    for m in ids:
        write_synthetic_model(out / "models" / m, m, rng, n_views=views, width=size, height=size)
    infos = [write_shard(str(out / "split"), k, [(m, out / "models" / m) for m in ids[j:j + per_shard]])
             for k, j in enumerate(range(0, models, per_shard))]
    (out / "split" / "manifest.json").write_text(json.dumps(
        {"schema": "wireframe100k.manifest/1", "shards": [s.to_dict() for s in infos]}))
    return {"kind": "synthetic (analytic images in the real layout, packed with write_shard)",
            "models": models, "views_per_model": views, "size": [size, size], "shards": len(infos)}


def ceiling(urls: list[str], repeat: int) -> dict:
    """Views/s of reading the shards and decoding each view's rgb/fg PNG (cv2.imdecode) and depth
    EXR (OpenEXR) in a plain loop, nothing else."""
    import OpenEXR

    n, t = 0, 0.0
    for _ in range(repeat):
        t0 = time.perf_counter()
        for url in urls:
            with tarfile.open(url, mode="r|") as tar:
                for info in tar:
                    name = info.name
                    data = tar.extractfile(info).read()
                    if name.endswith(".rgb.png"):
                        cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
                        n += 1
                    elif name.endswith(".fg.png"):
                        cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_GRAYSCALE)
                    elif name.endswith(".depth.exr"):
                        with OpenEXR.File(io.BytesIO(data)) as f:
                            f.channels()["Z"].pixels
        t += time.perf_counter() - t0
    return {"views": n, "seconds": round(t, 3), "views_per_s": round(n / t, 1)}


def loader_rate(split: str, workers: int, masks: str, views, epochs: int) -> dict:
    import torch

    from wireframe100k.data import Wireframe100K

    ds = Wireframe100K(split, views=views, seed=0, masks=masks)
    dl = torch.utils.data.DataLoader(ds, batch_size=None, num_workers=workers,
                                     persistent_workers=False, prefetch_factor=4 if workers else None)
    n, t = 0, 0.0
    for epoch in range(epochs):
        ds.set_epoch(epoch)
        it = iter(dl)
        first = next(it)  # worker start-up is not throughput
        t0 = time.perf_counter()
        for s in it:
            n += len(s["view_ids"])
        t += time.perf_counter() - t0
        del first
    return {"workers": workers, "masks": masks, "views": n, "seconds": round(t, 3),
            "views_per_s": round(n / t, 1), "views_per_s_per_worker": round(n / t / max(1, workers), 1)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", help="a split folder (manifest.json); default: a synthetic build")
    ap.add_argument("--models", type=int, default=12)
    ap.add_argument("--views", type=int, default=24, help="views per synthetic model")
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--epochs", type=int, default=2)
    args = ap.parse_args()

    from wireframe100k.data import shard_urls

    with tempfile.TemporaryDirectory() as tmp:
        if args.data:
            split, build = args.data, {"kind": "given", "path": args.data}
        else:
            t0 = time.perf_counter()
            build = make_build(Path(tmp), args.models, args.views, args.size, per_shard=2)
            build["build_seconds"] = round(time.perf_counter() - t0, 1)
            split = str(Path(tmp) / "split")
        urls = shard_urls(split)
        result = {"build": build, "cpu_count": os.cpu_count(),
                  "ceiling_1core": ceiling(urls, args.epochs), "loader": []}
        for masks in ("dense", "sparse"):
            for workers in (1, 2):
                result["loader"].append(loader_rate(split, workers, masks, (2, 12), args.epochs))
        ceil = result["ceiling_1core"]["views_per_s"]
        for r in result["loader"]:
            r["fraction_of_ceiling_per_worker"] = round(r["views_per_s_per_worker"] / ceil, 3)
        one = [r for r in result["loader"] if r["workers"] == 1]
        result["goals"] = {
            "views_per_s_per_core>=100": all(r["views_per_s"] >= 100 for r in one),
            "fraction_of_ceiling>=0.8": all(r["fraction_of_ceiling_per_worker"] >= 0.8 for r in one),
        }
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
