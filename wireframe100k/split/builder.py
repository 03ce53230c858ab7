"""Build or resume a split: plan shards, skip finished ones, run the rest, keep the manifest.

State of a split folder, and how a build moves it on (each step atomic):

- a shard is *done* when ``_shards/shard-NNNNNN.json`` exists for this recipe hash and the tar it
  names has the recorded size; anything else (no record, a temp file, a record of another recipe)
  is *todo*;
- a build sweeps temporary files, runs the todo shards (or exactly ``--shards`` / ``--models``),
  and after every finished shard rewrites ``manifest.json`` and ``failures.jsonl`` from the records.

So a build killed at any moment is resumed by running it again.
"""

from __future__ import annotations

import importlib.metadata
import json
import logging
import platform
import time
from dataclasses import dataclass, field

import fsspec
from tqdm import tqdm

from ..errors import BuildError
from ..layout import encode_json
from ..recipe import Recipe
from .datasheet import write_datasheet
from .shard_job import RECORDS_DIR, ShardJob, read_record, record_is_valid
from .shards import TMP_MARK, shard_name, write_atomic

log = logging.getLogger(__name__)

MANIFEST = "manifest.json"
FAILURES = "failures.jsonl"
MANIFEST_SCHEMA = "wireframe100k.manifest/1"


@dataclass
class BuildPlan:
    recipe: Recipe
    shards: list[tuple]  # shard index -> tuple of cad.ModelSpec
    selection: object = None  # corpus.select.Selection when the source has 'select'

    @classmethod
    def make(cls, recipe: Recipe) -> BuildPlan:
        from ..cad import list_models

        selection = None
        if recipe.source.select is not None:  # ABC models chosen from a survey (docs/abc.md)
            from ..corpus.select import selected_specs

            specs, selection = selected_specs(recipe)
        else:
            specs = list_models(recipe.source)
        if not specs:
            raise BuildError(f"the recipe's source ({recipe.source.kind}) lists no models")
        n = recipe.shards.models_per_shard
        return cls(recipe, [tuple(specs[i:i + n]) for i in range(0, len(specs), n)], selection)

    def shard_of(self) -> dict[str, int]:
        return {s.model_id: i for i, specs in enumerate(self.shards) for s in specs}


@dataclass
class BuildSummary:
    out: str
    shards_built: list[int] = field(default_factory=list)
    shards_skipped: list[int] = field(default_factory=list)
    shards_lost: list[int] = field(default_factory=list)
    models_ok: int = 0
    models_failed: int = 0
    views: int = 0
    seconds: float = 0.0


def _versions() -> dict:
    out = {"wireframe100k": importlib.metadata.version("wireframe100k"),
           "python": platform.python_version()}
    for dist in ("bpy", "numpy", "cadquery-ocp", "cadquery", "opencv-python-headless"):
        try:
            out[dist] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            out[dist] = None
    return out


def _read_json(fs, path):
    with fs.open(path, "rb") as f:
        return json.loads(f.read())


def _sweep_temporaries(fs, root: str) -> list[str]:
    """Remove what a killed build left half-written (``*.tmp-*`` files)."""
    swept = []
    for d in (root, f"{root}/{RECORDS_DIR}"):
        if not fs.exists(d):
            continue
        for p in fs.ls(d, detail=False):
            if TMP_MARK in p.rsplit("/", 1)[-1]:
                fs.rm(p)
                swept.append(p)
    return swept


def load_records(fs, root: str, plan: BuildPlan) -> dict[int, dict]:
    """The records of the shards that are done for this recipe, by shard index."""
    out = {}
    for i in range(len(plan.shards)):
        rec = read_record(fs, root, i)
        if rec is not None and rec["recipe_hash"] == plan.recipe.hash and record_is_valid(fs, root, rec):
            out[i] = rec
    return out


def write_manifest(fs, root: str, plan: BuildPlan, recipe_text: str, records: dict[int, dict]) -> dict:
    """Rewrite ``manifest.json`` and ``failures.jsonl`` from the shard records (atomically)."""
    shards, failures, stage_totals = [], [], {}
    models = views = 0
    for i in sorted(records):
        rec = records[i]
        entry = dict(rec["shard"])
        entry["stage_seconds"] = {}
        for m in rec["models"].values():
            views += m["views"]
            for stage, s in m["stage_seconds"].items():
                entry["stage_seconds"][stage] = entry["stage_seconds"].get(stage, 0.0) + s
                stage_totals[stage] = stage_totals.get(stage, 0.0) + s
        entry["models"] = rec["models"]
        entry["failed"] = [f["model_id"] for f in rec["failures"]]
        entry["wall_seconds"] = rec["wall_seconds"]
        shards.append(entry)
        models += len(rec["shard"]["model_ids"])
        failures += [{**f, "shard": i} for f in rec["failures"]]
    manifest = {
        "schema": MANIFEST_SCHEMA,
        "recipe": recipe_text,
        "recipe_parsed": plan.recipe.model_dump(mode="json"),
        "recipe_hash": plan.recipe.hash,
        "versions": _versions(),
        "shards_planned": len(plan.shards),
        "shards": shards,
        "totals": {"shards": len(shards), "models": models, "failed": len(failures), "views": views,
                   "stage_seconds": stage_totals},
        "complete": len(shards) == len(plan.shards),
    }
    write_atomic(fs, f"{root}/{MANIFEST}", encode_json(manifest))
    write_atomic(fs, f"{root}/{FAILURES}", "".join(json.dumps(f) + "\n" for f in failures).encode())
    return manifest


def _check_recipe(fs, root: str, recipe: Recipe, overwrite: bool) -> None:
    path = f"{root}/{MANIFEST}"
    if not fs.exists(path):
        return
    old = _read_json(fs, path)
    if old.get("recipe_hash") == recipe.hash:
        return
    if not overwrite:
        raise BuildError(f"{path} was built from another recipe (hash {old.get('recipe_hash', '?')[:12]}, "
                         f"now {recipe.hash[:12]}); pass --overwrite to rebuild it from this recipe")
    log.warning("--overwrite: removing the split built from recipe %s", old.get("recipe_hash", "?")[:12])
    for p in fs.ls(root, detail=False):
        name = p.rsplit("/", 1)[-1]
        if name.startswith("shard-") or name in (MANIFEST, FAILURES, RECORDS_DIR):
            fs.rm(p, recursive=True)


def select_jobs(plan: BuildPlan, records: dict[int, dict], out_url: str, threads: int,
                shards: list[int] | None = None, models: list[str] | None = None) -> tuple[list, list]:
    """(jobs to run, indices skipped as done)."""
    n = len(plan.shards)
    if shards is not None:
        bad = [i for i in shards if not 0 <= i < n]
        if bad:
            raise BuildError(f"--shards {bad}: this split has shards 0..{n - 1}")
        return [ShardJob(plan.recipe, i, plan.shards[i], out_url, threads) for i in sorted(set(shards))], []
    if models is not None:
        where = plan.shard_of()
        unknown = [m for m in models if m not in where]
        if unknown:
            raise BuildError(f"--models: not in this recipe's source: {', '.join(unknown)}")
        by_shard: dict[int, set] = {}
        for m in models:
            by_shard.setdefault(where[m], set()).add(m)
        return [ShardJob(plan.recipe, i, plan.shards[i], out_url, threads, frozenset(ms))
                for i, ms in sorted(by_shard.items())], []
    jobs, skipped = [], []
    for i, specs in enumerate(plan.shards):
        if i in records:
            skipped.append(i)
        else:
            jobs.append(ShardJob(plan.recipe, i, specs, out_url, threads))
    return jobs, skipped


def build_split(recipe: Recipe, recipe_text: str, out_url: str, executor, threads: int,
                shards: list[int] | None = None, models: list[str] | None = None,
                overwrite: bool = False, show_progress: bool = True) -> BuildSummary:
    """Build (or resume, or partly rebuild) the split of ``recipe`` into ``out_url``."""
    t0 = time.time()
    fs, root = fsspec.core.url_to_fs(out_url)
    root = root.rstrip("/")
    fs.makedirs(f"{root}/{RECORDS_DIR}", exist_ok=True)
    _check_recipe(fs, root, recipe, overwrite)
    for p in _sweep_temporaries(fs, root):
        log.info("removed a temporary file left by an earlier build: %s", p)
    plan = BuildPlan.make(recipe)
    for name, data in (plan.selection.files() if plan.selection is not None else {}).items():
        write_atomic(fs, f"{root}/{name}", data)
    records = load_records(fs, root, plan)
    jobs, skipped = select_jobs(plan, records, out_url, threads, shards, models)
    summary = BuildSummary(out=out_url, shards_skipped=skipped)
    write_manifest(fs, root, plan, recipe_text, records)
    total = sum(len(j.specs) if j.only_models is None else len(j.only_models) for j in jobs)
    bar = tqdm(total=total, unit="model", disable=not show_progress, dynamic_ncols=True,
               desc=f"{recipe.name}: {len(jobs)} shard(s) to build, {len(skipped)} done")

    def progress(model_id: str, views: int, failed: bool) -> None:
        summary.views += views
        summary.models_ok += not failed
        summary.models_failed += failed
        bar.update(1)
        elapsed = max(time.time() - t0, 1e-9)
        bar.set_postfix(views_per_s=f"{summary.views / elapsed:.2f}", failed=summary.models_failed)

    try:
        for job, outcome in executor.run(jobs, progress):
            if isinstance(outcome, Exception):
                summary.shards_lost.append(job.index)
                log.error("shard %s was not built: %s: %s", shard_name(job.index),
                          type(outcome).__name__, outcome)
                continue
            summary.shards_built.append(job.index)
            records[job.index] = outcome
            write_manifest(fs, root, plan, recipe_text, records)
    finally:
        bar.close()
    write_datasheet(fs, root, plan)
    summary.seconds = time.time() - t0
    return summary
