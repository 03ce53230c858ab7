"""Loader throughput: views/s of ``Wireframe100K`` through a DataLoader with 1 and 2 worker
processes, beside the ceiling: decoding the same files with OpenCV (PNG) and OpenEXR alone in a
plain loop on one core. The loader decodes its PNGs with Wuffs where ``pywuffs`` is installed
(``layout.decode_png``), faster than OpenCV, so the loop is also timed with the loader's own
decoders: the fraction of that one is what the loader's own work costs. Prints one JSON object.

    .venv/bin/python benchmarks/bench_loader.py                 # synthetic 512x512 build
    .venv/bin/python benchmarks/bench_loader.py --data out/bench-512   # a real split folder

    # real renders at 512 x 512 for --data (4 parts x 12 views, ~4 min on 2 cores):
    .venv/bin/wireframe100k build recipes/bench-512.yaml --out out/bench-512

Without ``--data`` the build is synthetic (``wireframe100k.data.synthetic`` model folders packed
into shards with ``split.shards.write_shard``): same files and codecs as a real build, but the
images are analytic noise, so their PNGs are larger than renders'; the output says so.
Goals: >= 100 views per CPU-second (main process and workers together) and >= 80 % of the
ceiling's views per CPU-second.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import tarfile
import tempfile
import time
from pathlib import Path

import numpy as np


def make_build(out: Path, models: int, views: int, size: int, per_shard: int) -> dict:
    from wireframe100k.data.synthetic import write_synthetic_model
    from wireframe100k.split.shards import write_shard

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


def ceiling(urls: list[str], decoders: str) -> dict:
    """Reading the shards and decoding each view's rgb/fg PNG and depth EXR (OpenEXR,
    ``layout.decode_depth_exr``) in a plain loop, nothing else: {views, wall, cpu} (seconds).
    ``decoders`` names the PNG decoder: "opencv" (``layout.decode_png_opencv``, cv2.imdecode: the
    issue's ceiling) or "loader" (``layout.decode_png``, the loader's own: Wuffs where installed;
    what the loader adds to its decoding shows against this one)."""
    from wireframe100k import layout

    png = {"opencv": layout.decode_png_opencv, "loader": layout.decode_png}[decoders]
    n = 0
    t0, c0 = time.perf_counter(), time.process_time()
    for url in urls:
        with tarfile.open(url, mode="r|") as tar:
            for info in tar:
                name = info.name
                data = tar.extractfile(info).read()
                if name.endswith(".rgb.png"):
                    png(data, 3)
                    n += 1
                elif name.endswith(".fg.png"):
                    png(data, 1)
                elif name.endswith(".depth.exr"):
                    layout.decode_depth_exr(data)
    return {"views": n, "wall": time.perf_counter() - t0, "cpu": time.process_time() - c0}


def _proc_cpu(pid: int) -> float:
    """CPU seconds (user + system) of a live process, from /proc (Linux)."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def loader(split: str, workers: int, masks: str, image_dtype: str, batch_views: int | None, epochs: int) -> dict:
    """``epochs`` epochs of ``Wireframe100K`` (views 2-12) through one DataLoader with persistent
    workers, timed once every worker has delivered an item (worker start-up excluded: a training
    run pays it once): wall-clock rate, and CPU seconds of the main process and the workers over
    the same window. The other workers' items in flight at the start make the window's rate up to
    one item per worker optimistic: small for samples, a few % for batches of 48 views."""
    import torch

    from wireframe100k.data import Wireframe100K

    ds = Wireframe100K(split, views=(2, 12), seed=0, masks=masks, image_dtype=image_dtype,
                       batch_views=batch_views)
    dl = torch.utils.data.DataLoader(ds, batch_size=None, num_workers=workers,
                                     persistent_workers=workers > 0,
                                     prefetch_factor=2 if workers else None)
    it = iter(dl)
    for _ in range(max(1, workers)):  # one item from each worker: all of them are past start-up
        next(it)
    pids = [w.pid for w in getattr(it, "_workers", [])]
    n, t0, c0 = 0, time.perf_counter(), time.process_time() + sum(map(_proc_cpu, pids))
    for epoch in range(epochs):
        if epoch:
            it = iter(dl)
        for s in it:
            n += int(s["view_valid"].sum()) if batch_views else len(s["view_ids"])
    wall, cpu = time.perf_counter() - t0, time.process_time() + sum(map(_proc_cpu, pids)) - c0
    return {"views": n, "wall": wall, "cpu": cpu}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", help="a split folder (manifest.json); default: a synthetic build")
    ap.add_argument("--models", type=int, default=12)
    ap.add_argument("--views", type=int, default=24, help="views per synthetic model")
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--epochs", type=int, default=8,
                    help="epochs per DataLoader (persistent workers; long enough for the pools to warm up)")
    ap.add_argument("--rounds", type=int, default=3,
                    help="interleaved repetitions; the best rate of each is reported (shared machines are noisy)")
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
        # (workers, masks, images, batch_views): samples in the main process, then the options
        # the last two: what `wireframe100k train` uses (uint8 images and masks made on the GPU)
        configs = ([(w, m, "float32", None) for m in ("dense", "sparse") for w in (0, 1, 2)]
                   + [(1, "sparse", "uint8", None), (1, "sparse", "float32", 48), (2, "sparse", "float32", 48),
                      (1, "sparse", "uint8", 48), (2, "sparse", "uint8", 48)])
        ceilings = ("opencv", "loader")
        runs: dict = {c: [] for c in ceilings}
        for _ in range(args.rounds):
            for c in ceilings:
                runs[c].append(ceiling(urls, c))
            for c in configs:
                runs.setdefault(c, []).append(loader(split, *c, epochs=args.epochs))
        best = {c: (max(x["views"] / x["wall"] for x in runs[c]), max(x["views"] / x["cpu"] for x in runs[c]))
                for c in ceilings}
        ceil_cpu, own_cpu = best["opencv"][1], best["loader"][1]
        result = {"build": build, "cpu_count": os.cpu_count(), "load_average": os.getloadavg(),
                  "rounds": args.rounds,
                  "note": "best of the rounds; loader rates from the first sample on, persistent "
                          "workers; views_per_cpu_s = views per CPU-second of the main process and "
                          "the workers together (robust to other load on the machine)",
                  "ceiling_1core": {"views_per_s": round(best["opencv"][0], 1), "views_per_cpu_s": round(ceil_cpu, 1),
                                    "decoders": "cv2.imdecode + OpenEXR (the issue's ceiling)"},
                  "own_decoders_1core": {"views_per_s": round(best["loader"][0], 1),
                                         "views_per_cpu_s": round(own_cpu, 1),
                                         "decoders": "layout.decode_png (Wuffs where installed) + OpenEXR"},
                  "png_decoder": "wuffs" if importlib.util.find_spec("pywuffs") else "opencv",
                  "loader": []}
        for c in configs:
            w, m, dt, bv = c
            wall = max(x["views"] / x["wall"] for x in runs[c])
            cpu = max(x["views"] / x["cpu"] for x in runs[c])
            result["loader"].append({
                "workers": w, "masks": m, "images": dt, "batch_views": bv, "views_per_s": round(wall, 1),
                "views_per_s_per_worker": round(wall / max(1, w), 1),
                "views_per_cpu_s": round(cpu, 1), "fraction_of_ceiling_per_cpu_s": round(cpu / ceil_cpu, 3),
                "fraction_of_own_decoders_per_cpu_s": round(cpu / own_cpu, 3)})
        one = {f'{x["masks"]}/{x["images"]}' + (f'/batches of {x["batch_views"]}' if x["batch_views"] else ""): x
               for x in result["loader"] if x["workers"] == 1}
        result["goals"] = {
            "views_per_cpu_s>=100": {k: x["views_per_cpu_s"] >= 100 for k, x in one.items()},
            "fraction_of_ceiling>=0.8": {k: x["fraction_of_ceiling_per_cpu_s"] >= 0.8 for k, x in one.items()},
        }
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
