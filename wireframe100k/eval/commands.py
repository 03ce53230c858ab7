"""CLI: ``wireframe100k eval PRED GT``."""

from __future__ import annotations

import sys
from pathlib import Path

from ..layout import write_json


def register(sub) -> None:
    p = sub.add_parser(
        "eval", help="score predicted curves against the ground truth (accuracy, completeness, F-score)",
        description="Score PRED against GT in the ABC-NEF unit-cube frame of each GT model. PRED and "
                    "GT are curves.json files, folders of them (matched by model id), or (GT) a build: "
                    "a shard, a split folder or a folder of model folders.")
    p.add_argument("pred", help="predicted curves.json, or a folder of them")
    p.add_argument("gt", help="ground-truth curves.json, a folder of them, or a build")
    p.add_argument("--align", choices=["none", "umeyama"], default="none",
                   help="umeyama: fit a similarity first (for predictions in an unknown frame)")
    p.add_argument("--curves", choices=["sharp", "non_seam", "all"], default="sharp",
                   help="which GT curves count (default sharp, as the ABC-NEF benchmark)")
    p.add_argument("--spacing-mm", type=float, default=1.0, help="sample spacing, mm of the eval frame")
    p.add_argument("--thresholds-mm", type=lambda s: tuple(float(x) for x in s.split(",")),
                   default=(5.0, 10.0, 20.0, 30.0), help="comma-separated, default 5,10,20,30")
    p.add_argument("--min-visible-px", type=int, default=0,
                   help="leave out GT curves with fewer mask pixels than this over all views (GT must "
                        "be a build; e.g. 1: only curves some view sees)")
    p.add_argument("--missing-as-empty", action="store_true",
                   help="score GT models without a prediction as empty predictions (default: skip, listed)")
    p.add_argument("--json", dest="json_out", help="write every number to this JSON file")
    p.set_defaults(func=cmd_eval)


def cmd_eval(args) -> int:
    from ..curves import CurvesDocument
    from ..errors import WireframeError
    from .evaluate import EvalSettings, evaluate, format_table, mean_row
    from .metrics import MM
    from .sources import load_curve_sets

    if not args.spacing_mm > 0:
        raise WireframeError(f"--spacing-mm must be positive, got {args.spacing_mm}", stage="eval")
    settings = EvalSettings(spacing=args.spacing_mm * MM, thresholds_mm=args.thresholds_mm,
                            curves=args.curves, align=args.align)
    preds, gts = load_curve_sets(args.pred), load_curve_sets(args.gt)
    if len(preds) == 1 and len(gts) == 1:  # one file against one file: ids need not agree
        pairs = [(next(iter(preds.values())), next(iter(gts.values())))]
        missing, extra = [], []
    else:
        missing = sorted(set(gts) - set(preds))
        extra = sorted(set(preds) - set(gts))
        ids = sorted(set(gts) & set(preds)) + (missing if args.missing_as_empty else [])
        pairs = [(preds.get(m) or CurvesDocument(model_id=m, curves=[]), gts[m]) for m in sorted(ids)]
    if not pairs:
        raise WireframeError(f"no model of {args.pred} is in {args.gt}", stage="eval")
    seen = None
    if args.min_visible_px > 0:
        from .sources import load_visibility

        seen = {m: {c for c, n in vis.items() if n >= args.min_visible_px}
                for m, vis in load_visibility(args.gt).items()}
    rows = [evaluate(p, g, settings, None if seen is None else seen.get(g.model_id, set())) for p, g in pairs]
    mean = mean_row(rows)
    print(format_table(rows, mean if len(rows) > 1 else None))
    if missing:
        print(f"{len(missing)} GT model(s) without a prediction "
              f"({'scored as empty' if args.missing_as_empty else 'skipped'}): {', '.join(missing[:10])}"
              f"{' ...' if len(missing) > 10 else ''}", file=sys.stderr)
    if extra:
        print(f"{len(extra)} predicted model(s) not in GT, ignored: {', '.join(extra[:10])}", file=sys.stderr)
    if args.json_out:
        write_json(Path(args.json_out), {"settings": settings.to_dict(), "models": rows, "mean": mean,
                                         "missing": missing, "extra": extra})
    return 0
