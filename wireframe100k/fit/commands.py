"""CLI: ``wireframe100k fit DIR --model ID --masks gt|PRED_DIR --out pred.json``."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from ..layout import write_json


def _csv_ints(text: str) -> list[int]:
    try:
        return [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated view numbers, got {text!r}") from None


def register(sub) -> None:
    p = sub.add_parser(
        "fit", help="fit parametric curves to a model's multi-view instance masks",
        description="Lift the instance masks of every view through depth and cameras, initialise a "
                    "line, ellipse or Bezier per instance (RANSAC, BIC), refine all jointly with Adam, "
                    "and write the curves (world frame) as a curves.json. Settings: docs/fit_eval.md.")
    p.add_argument("dir", help="a build: split folder, shard, folder of model folders, or one model folder")
    p.add_argument("--model", help="model id (may be left out when DIR holds one model)")
    p.add_argument("--masks", default="gt",
                   help="'gt' (the build's instance masks) or PRED_DIR with <model>/vNNN.curves.npz "
                        "and <model>/instances.json (default gt)")
    p.add_argument("--out", required=True, help="curves.json to write")
    p.add_argument("--views", type=_csv_ints, help="use only these views, e.g. 0,4,8 (default: all, or "
                                                   "those with predictions)")
    p.add_argument("--iterations", type=int, help="Adam iterations (default 300)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="any other fit setting, e.g. --set w_manhattan=0 (repeatable)")
    p.add_argument("--stats", help="write timings per phase and lifting counts to this JSON file")
    p.set_defaults(func=cmd_fit)


def _settings(args):
    from ..errors import WireframeError
    from .settings import FitSettings

    fields = {f.name: f for f in dataclasses.fields(FitSettings)}
    kw = {}
    for item in args.set:
        key, sep, value = item.partition("=")
        if not sep or key not in fields:
            raise WireframeError(f"--set {item!r}: expected KEY=VALUE with KEY one of {', '.join(fields)}",
                                 stage="fit")
        kind = type(getattr(FitSettings(), key))
        try:
            kw[key] = (value.lower() in ("1", "true", "yes")) if kind is bool else kind(value)
        except ValueError:
            raise WireframeError(f"--set {item!r}: {key} expects {kind.__name__}, got {value!r}", stage="fit") from None
    if args.iterations is not None:
        kw["iterations"] = args.iterations
    return FitSettings(**kw)


def cmd_fit(args) -> int:
    from ..data import list_model_ids, read_model
    from ..errors import WireframeError
    from .fit import fit, load_predictions

    settings = _settings(args)
    model_id = args.model
    if model_id is None:
        ids = list_model_ids(args.dir)
        if len(ids) != 1:
            raise WireframeError(f"{args.dir} holds {len(ids)} models; pass --model", stage="fit")
        model_id = ids[0]
    masks, views = "gt", args.views
    if args.masks != "gt":
        masks = load_predictions(args.masks, model_id)
        views = [v for v in sorted(masks.views) if views is None or v in views]
    model = read_model(args.dir, model_id, views=views)
    result = fit(model, masks, settings)
    doc = result.document
    if args.masks != "gt":
        doc.source["masks"] = str(args.masks)
    doc.save(Path(args.out))
    types = ", ".join(f"{n} {t}" for t, n in result.stats["types"].items() if n)
    t = result.timings
    print(f"{doc.model_id}: {len(doc.curves)} curves ({types or 'none'}) from {len(doc.source['views'])} views "
          f"in {t['total']:.1f} s (lift {t['lift']:.1f}, init {t['init']:.1f}, refine {t['refine']:.1f}) "
          f"-> {args.out}")
    skipped = result.stats["skipped"]
    if skipped:
        print(f"{doc.model_id}: {len(skipped)} instance(s) not fitted: "
              + "; ".join(f"id {k['id']}: {k['reason']}" for k in skipped))
    if args.stats:
        write_json(Path(args.stats), {"model_id": doc.model_id, "timings_s": t, "stats": result.stats,
                                      "settings": settings.to_dict()})
    return 0
