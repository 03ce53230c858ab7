"""Scene statistics (no rendering): what a recipe's scene sampler draws, and how well views frame
their object. Quality figures for docs/render.md, not speed.

    .venv/bin/python benchmarks/bench_scenes.py [--recipe RECIPE] [--scenes 1000] [--views 2000]

Part 1 (``framing``): for a 1 m cube, a 1 x 1 x 0.1 plate and a 1 x 0.2 x 0.2 bar (largest side 1 m,
bottom on z = 0, as the CAD stage normalises), ``--views`` views each drawn as a build draws them
(models of ``views.count`` views, one generator per model) with the recipe's cameras, and with
``framing: free`` for comparison: the share of views with a bbox corner outside the image (target
0 for the default ``framing: whole``) and the smallest distance of a corner to the image edge, in
pixels. Part 2 (``draws``): ``--scenes`` scenes of the recipe (one per model id, a 1 x 0.8 x 0.3
box): how often each lighting, HDRI, material and ground kind is drawn, and the ranges of the
continuous draws. Prints one JSON object, then the tables as Markdown.
"""

from __future__ import annotations

import argparse
import json
from collections import Counter

import numpy as np

from wireframe100k.cameras import project
from wireframe100k.recipe import Recipe, load_recipe, model_rng
from wireframe100k.scene import sample_cameras, sample_scene
from wireframe100k.scene.framing import bbox_corners

SHAPES = {"cube 1 x 1 x 1": (1.0, 1.0, 1.0), "plate 1 x 1 x 0.1": (1.0, 1.0, 0.1), "bar 1 x 0.2 x 0.2": (1.0, 0.2, 0.2)}


def _bbox(size):
    x, y, z = size
    return np.array([[-x / 2, -y / 2, 0.0], [x / 2, y / 2, z]])


def framing(recipe: Recipe, n_views: int) -> dict:
    out = {}
    per_model = recipe.views.count
    W, H = recipe.views.width, recipe.views.height
    for name, size in SHAPES.items():
        bbox, row = _bbox(size), {}
        for mode in ("whole", "free"):
            cfg = recipe.cameras.model_copy(update={"framing": mode})
            outside, margins, done, m = 0, [], 0, 0
            while done < n_views:
                k = min(per_model, n_views - done)
                for cam in sample_cameras(cfg, W, H, k, bbox, model_rng(recipe.seed, f"frame{m}", "cameras")):
                    uv, z = project(bbox_corners(bbox), cam["K"], cam["w2c"])
                    edge = np.minimum.reduce([uv[:, 0] + 0.5, W - 0.5 - uv[:, 0], uv[:, 1] + 0.5, H - 0.5 - uv[:, 1]])
                    edge = np.where(z > 0, edge, -np.inf)
                    outside += bool(edge.min() < 0)
                    margins.append(float(edge.min()))
                done, m = done + k, m + 1
            row[mode] = {"share_outside": round(outside / n_views, 4),
                         "min_corner_margin_px": round(min(margins), 2),
                         "median_corner_margin_px": round(float(np.median(margins)), 2)}
        out[name] = row
    return out


def _span(values) -> list[float]:
    return [round(float(np.min(values)), 3), round(float(np.max(values)), 3)]


def draws(recipe: Recipe, n: int) -> dict:
    bbox = [[-0.5, -0.4, 0.0], [0.5, 0.4, 0.3]]
    c = {k: Counter() for k in ("lighting", "hdri", "extra_lights", "metallic", "clearcoat", "texture",
                                "ground_texture")}
    rough, ground_rough = [], []
    for i in range(n):
        s = sample_scene(recipe, f"m{i:06d}", bbox)
        lit, mat, gr = s["lighting"], s["material"], s["ground"]
        c["lighting"][lit["kind"]] += 1
        c["hdri"][lit["hdri"]["name"] if lit["kind"] == "hdri" else "(sky)"] += 1
        c["extra_lights"][str(len(lit["lights"]))] += 1
        c["metallic"]["metal" if mat["metallic"] else "dielectric"] += 1
        c["clearcoat"]["coat" if mat["coat_weight"] > 0 else "none"] += 1
        c["texture"][(mat["texture"] or {}).get("kind", "plain")] += 1
        c["ground_texture"][((gr.get("texture") or {}).get("kind", "plain")) if gr["enabled"] else "off"] += 1
        rough.append(mat["roughness"])
        if gr["enabled"]:
            ground_rough.append(gr["roughness"])
    out = {k: {name: round(v / n, 3) for name, v in sorted(cnt.items())} for k, cnt in c.items()}
    out["roughness_range"], out["ground_roughness_range"] = _span(rough), _span(ground_rough)
    return out


def markdown(result: dict) -> str:
    lines = ["| object | framing: whole (default): views with a corner outside | min / median corner "
             "margin, px | framing: free: views with a corner outside |", "| --- | --- | --- | --- |"]
    for name, row in result["framing"].items():
        w, f = row["whole"], row["free"]
        lines.append(f"| {name} | {100 * w['share_outside']:.1f} % | {w['min_corner_margin_px']} / "
                     f"{w['median_corner_margin_px']} | {100 * f['share_outside']:.1f} % |")
    lines += ["", "| draw | share of scenes |", "| --- | --- |"]
    for key, shares in result["draws"].items():
        if key.endswith("_range"):
            lines.append(f"| {key.replace('_', ' ')} | {shares[0]} - {shares[1]} |")
        else:
            lines.append(f"| {key.replace('_', ' ')} | " + ", ".join(f"{k} {100 * v:.1f} %" for k, v in shares.items())
                         + " |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--recipe", help="recipe YAML (default: the recipe defaults, 50 views at 512x512)")
    ap.add_argument("--scenes", type=int, default=1000)
    ap.add_argument("--views", type=int, default=2000)
    args = ap.parse_args()
    recipe = load_recipe(args.recipe) if args.recipe else Recipe(name="defaults")
    result = {"recipe": args.recipe or "(defaults)", "views_per_shape": args.views,
              "framing": framing(recipe, args.views), "target_share_outside_whole": 0.0,
              "scenes": args.scenes, "draws": draws(recipe, args.scenes)}
    print(json.dumps(result, indent=1))
    print(markdown(result))


if __name__ == "__main__":
    main()
