"""CLI: ``qa`` (label QA of a model, a folder of models or a split) and ``show`` (contact sheet)."""

from __future__ import annotations

import json
from pathlib import Path

from ..errors import MaskError


def register(sub) -> None:
    p = sub.add_parser("qa", help="label QA of curve masks (model folder, folder of models, split)",
                       description="Figures per model and for the whole set: share of mask pixels near "
                                   "a depth/normal discontinuity, share of visible sharp-curve length "
                                   "left undrawn, reprojection error of lifted mask pixels, curves seen "
                                   "in one view only, worst views. Exit code 1 if a threshold fails.")
    p.add_argument("dir", help="a model folder, a folder of model folders, a shard or a split folder")
    p.add_argument("--json", help="write the full QA report (summary + per model, per view) here")
    p.add_argument("--recipe", help="recipe YAML whose masks section to use (default: the split's "
                                    "manifest recipe, else the defaults)")
    p.add_argument("--min-discontinuity-share", type=float, help="fail below (default: recipe)")
    p.add_argument("--max-undrawn-share", type=float, help="fail above (default: recipe)")
    p.add_argument("--max-reprojection-px", type=float, help="fail above, pixel footprints")
    p.set_defaults(func=cmd_qa)

    p = sub.add_parser("show", help="contact sheet of one model: views with curve masks, 3D curves",
                       description="Every view's RGB with the curve masks overlaid (one colour per curve "
                                   "id, the same in every view) beside a 3D plot of the curves by type.")
    p.add_argument("dir", help="a model folder, a folder of model folders, a shard or a split folder")
    p.add_argument("--model", help="model id (default: the first model)")
    p.add_argument("--out", required=True, help="PNG to write")
    p.add_argument("--thumb", type=int, default=256, help="side of one view in the sheet, pixels")
    p.add_argument("--cols", type=int, help="views per row (default: about 1.6 x rows)")
    p.set_defaults(func=cmd_show)


def _mask_config(args, source: Path):
    from ..recipe import MaskConfig, load_recipe, parse_recipe

    if args.recipe:
        cfg = load_recipe(args.recipe).masks
    elif (source / "manifest.json").is_file():
        manifest = json.loads((source / "manifest.json").read_text())
        parsed = manifest.get("recipe_parsed")
        cfg = parse_recipe(parsed, where=str(source / "manifest.json")).masks if parsed else MaskConfig()
    else:
        cfg = MaskConfig()
    update = {k: v for k, v in (("qa_min_discontinuity_share", args.min_discontinuity_share),
                                ("qa_max_undrawn_share", args.max_undrawn_share),
                                ("qa_max_reprojection_px", args.max_reprojection_px)) if v is not None}
    return MaskConfig.model_validate({**cfg.model_dump(), **update}) if update else cfg


def _qa_sources(source: Path):
    """What ``qa_model`` takes, per model: folder paths for unpacked models (fast: no RGB decode),
    decoded models (``wireframe100k.data``) for shards and splits."""
    from .. import layout

    if (source / layout.CURVES_FILE).is_file():
        return [source]
    if source.is_dir() and not (source / "manifest.json").is_file():
        dirs = sorted(p for p in source.iterdir() if (p / layout.CURVES_FILE).is_file())
        if not dirs:
            raise MaskError("no curves.json, manifest.json or model folders here", path=source)
        return dirs
    from ..data import iter_models

    return iter_models(str(source))


def cmd_qa(args) -> int:
    from .. import layout
    from .qa import format_figure, format_summary, qa_model, summarize

    source = Path(args.dir)
    if not source.exists():
        raise MaskError("no such file or folder", path=source)
    cfg = _mask_config(args, source)
    models = []
    print(f"{'model':<24}{'views':>6}{'pixels':>10}{'disc.share':>12}{'undrawn':>10}{'reproj px':>10}"
          f"{'1-view':>8}")
    for src in _qa_sources(source):
        m = qa_model(src, cfg)
        models.append(m)
        print(f"{m['model_id']:<24}{m['views']:>6}{m['pixels']:>10}{m['discontinuity_share']:>12.4f}"
              f"{m['undrawn_share']:>10.4f}{format_figure(m['reprojection_median_px'], 3)}"
              f"{len(m['single_view_curves']):>8}")
    summary = summarize(models, cfg)
    print(format_summary(summary))
    if args.json:
        layout.write_json(args.json, {"summary": summary, "models": models})
    return 1 if summary["problems"] else 0


def cmd_show(args) -> int:
    from .. import layout
    from ..data import list_model_ids, read_model
    from .sheet import contact_sheet

    model_id = args.model
    if model_id is None:
        ids = list_model_ids(args.dir)
        if not ids:
            raise MaskError("no models here", path=args.dir)
        model_id = ids[0]
    model = read_model(args.dir, model_id)
    img = contact_sheet(model, thumb=args.thumb, cols=args.cols)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    layout.write_rgb(args.out, img)
    print(f"{args.out}: {model_id}, {len(model.views)} views, {img.shape[1]}x{img.shape[0]} px")
    return 0
