"""Oracle fitting at the default cameras: ground-truth masks of rendered procedural parts fitted
back to curves and scored by the ABC-NEF protocol, one row per model and the mean.

    .venv/bin/python benchmarks/bench_oracle_fit.py [--split DIR] [--recipe recipes/oracle-default-cameras.yaml]

Builds the recipe into ``--split`` (a temporary folder by default; an existing complete split is
reused), then per model: ``fit_model(model, "gt")`` with the default settings and ``evaluate``
against the curves seen in some view (``visible_curve_ids``, as ``tests/split``). Targets (issue
18): mean F@10 mm >= 0.95 and mean accuracy < 3 mm over >= 6 models. Prints a text table, then
one JSON object.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--recipe", default=str(REPO / "recipes" / "oracle-default-cameras.yaml"))
    ap.add_argument("--split", help="split folder (built if it has no complete manifest)")
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args(argv)

    import numpy as np

    from wireframe100k.data import list_model_ids, read_model
    from wireframe100k.eval import evaluate
    from wireframe100k.eval.sources import visible_curve_ids
    from wireframe100k.fit import fit

    split = Path(args.split or tempfile.mkdtemp(prefix="wf100k-oracle-")) / "split"
    manifest = split / "manifest.json"
    if not (manifest.is_file() and json.loads(manifest.read_text()).get("complete")):
        t = time.perf_counter()
        subprocess.run([sys.executable, "-m", "wireframe100k", "build", args.recipe, "--out", str(split),
                        "--workers", "1", "--threads", str(args.threads), "--no-progress"], check=True)
        print(f"built {split} in {time.perf_counter() - t:.0f} s", file=sys.stderr)
    rows = []
    for model_id in list_model_ids(split):
        model = read_model(split, model_id)
        result = fit(model, "gt")
        r = evaluate(result.document, model.curves, gt_ids=visible_curve_ids(model.views, 1))
        rows.append({"model": model_id, "n_gt": r["n_curves_gt"], "n_pred": r["n_curves_pred"],
                     "accuracy_mm": r["accuracy_mm"], "completeness_mm": r["completeness_mm"],
                     "f5": r["fscore"]["5"], "f10": r["fscore"]["10"],
                     "skipped": len(result.stats["skipped"]), "fit_s": result.timings["total"]})
    keys = ("accuracy_mm", "completeness_mm", "f5", "f10")
    mean = {k: float(np.mean([r[k] for r in rows])) for k in keys}
    print(f"{'model':<14}{'N_gt':>6}{'N_pred':>8}{'acc mm':>9}{'comp mm':>9}{'F@5':>7}{'F@10':>7}{'skipped':>9}")
    for r in rows:
        print(f"{r['model']:<14}{r['n_gt']:>6}{r['n_pred']:>8}{r['accuracy_mm']:>9.2f}{r['completeness_mm']:>9.2f}"
              f"{r['f5']:>7.3f}{r['f10']:>7.3f}{r['skipped']:>9}")
    print(f"{'mean':<28}{mean['accuracy_mm']:>9.2f}{mean['completeness_mm']:>9.2f}{mean['f5']:>7.3f}"
          f"{mean['f10']:>7.3f}")
    print(json.dumps({"recipe": args.recipe, "split": str(split), "models": rows, "mean": mean,
                      "target": {"mean_f10": ">= 0.95", "mean_accuracy_mm": "< 3", "models": ">= 6"}}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
