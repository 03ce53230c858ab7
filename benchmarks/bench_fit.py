"""Curve fitting speed: one model of ~30 curves from 12 views, 300 Adam iterations, one CPU core.

The model is the synthetic ``stepped`` part (two boxes, 24 edges, 4 circles/arcs, 2 Beziers = 30
curves) seen by 12 cameras at 512 x 512, with z-buffer depth and occlusion-aware GT masks
(``wireframe100k.fit.synthetic``). Timed per phase (lift, init, refine, total) over ``--repeat``
runs (median), with ``torch.set_num_threads(1)``; building the scene and importing torch are not
timed. Also reports the fit's quality (``wireframe100k.eval``) so a speed-up that breaks the fit
shows. The paper reports ~10 s per model on a GPU. Prints one JSON object.

    .venv/bin/python benchmarks/bench_fit.py
    .venv/bin/python benchmarks/bench_fit.py --iterations 150 --views 8 --repeat 1
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--part", default="stepped", choices=("simple", "stepped"))
    ap.add_argument("--views", type=int, default=12)
    ap.add_argument("--size", type=int, default=512, help="image width = height, pixels")
    ap.add_argument("--iterations", type=int, default=300)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)

    import numpy as np
    import torch

    from wireframe100k.eval import evaluate
    from wireframe100k.fit import FitSettings, fit
    from wireframe100k.fit.synthetic import synthetic_model

    torch.set_num_threads(1)
    t0 = time.perf_counter()
    model = synthetic_model(args.part, args.views, np.random.default_rng(0), args.size, args.size)
    scene_s = time.perf_counter() - t0
    settings = FitSettings(iterations=args.iterations, threads=1)
    runs, result = [], None
    for _ in range(args.repeat):
        result = fit(model, "gt", settings)
        runs.append(result.timings)
    metrics = evaluate(result.document, model.curves)
    out = {
        "benchmark": "fit",
        "model": model.model_id, "curves_gt": len(model.curves.curves), "views": args.views,
        "size": [args.size, args.size], "iterations": args.iterations, "threads": 1,
        "repeat": args.repeat,
        "seconds": {k: round(statistics.median(r[k] for r in runs), 3) for k in runs[0]},
        "seconds_per_iteration": round(statistics.median(r["refine"] for r in runs) / max(1, args.iterations), 5),
        "scene_build_s": round(scene_s, 3),
        "quality": {"curves_fitted": metrics["n_curves_pred"], "types": result.stats["types"],
                    "accuracy_mm": round(metrics["accuracy_mm"], 3),
                    "completeness_mm": round(metrics["completeness_mm"], 3),
                    "fscore": {k: round(v, 4) for k, v in metrics["fscore"].items()}},
        "lift_counts": result.stats["lift"],
        "machine": {"cpu_count": os.cpu_count(), "python": platform.python_version(),
                    "torch": torch.__version__, "load_avg_1m": round(os.getloadavg()[0], 2)},
        "paper_reference_s": 10.0,
    }
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
