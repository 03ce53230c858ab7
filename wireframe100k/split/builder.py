"""Build or resume a split: plan shards, skip finished ones, run the rest, keep the manifest.

State of a split folder, and how a build moves it on (each step atomic):

- ``_plan.json`` (``plan.BuildPlan``) names every shard's model ids and hashes the listing; a
  build whose source now lists other models says what changed and refuses, or with ``replan``
  rebuilds exactly the shards that changed (``plan.replan``);
- a shard is *done* when ``_shards/shard-NNNNNN.json`` exists for this recipe hash and the plan's
  model ids, and the tar it names has the recorded size; *busy* while another build holds its live
  lease (``lease``); anything else is *todo*;
- a build sweeps the temporary files of shards without a live lease, runs the todo shards (or
  exactly ``--shards`` / ``--models``; ``retry_failed`` adds the done shards that hold transient
  failures), and rewrites ``manifest.json`` and ``failures.jsonl`` after every 50th of the
  planned shards (``MANIFEST_WRITES``) or ``MANIFEST_EVERY_S`` seconds, and at the end.

So a build killed at any moment is resumed by running it again. The manifest holds no per-model
figures (those are in the records and the ``.qa.json`` files beside them), so it stays a few
hundred bytes a shard and writing it costs the driver little at 5,000 shards.
"""

from __future__ import annotations

import importlib.metadata
import json
import logging
import platform
import time
import uuid
from dataclasses import dataclass, field

import fsspec
from tqdm import tqdm

from ..errors import TRANSIENT_KINDS, BuildError
from ..recipe import Recipe
from .checkpoint import remove_work_area
from .datasheet import write_datasheet
from .lease import lease_is_live, read_lease
from .plan import PLAN_FILE, BuildPlan, PlanChange, check_model_ids, read_plan, replan, write_plan
from .shard_job import RECORDS_DIR, ShardJob, read_record, record_is_valid
from .shards import TMP_MARK, shard_name, write_atomic

log = logging.getLogger(__name__)

MANIFEST = "manifest.json"
FAILURES = "failures.jsonl"
MANIFEST_SCHEMA = "wireframe100k.manifest/2"
# The manifest is rewritten after a 50th of the planned shards (at least 10) or 300 s: about 50
# writes whatever the size, so the driver's writing grows linearly with the split, not squared.
MANIFEST_WRITES = 50
MANIFEST_EVERY_SHARDS_MIN = 10
MANIFEST_EVERY_S = 300.0


@dataclass
class BuildSummary:
    out: str
    shards_built: list[int] = field(default_factory=list)
    shards_skipped: list[int] = field(default_factory=list)
    shards_lost: list[int] = field(default_factory=list)
    shards_busy: list[int] = field(default_factory=list)  # held by another build's live lease
    plan_change: PlanChange | None = None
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


def _shard_of_temporary(name: str) -> int | None:
    """The shard index a temporary belongs to (``shard-000003.tar.tmp-..``,
    ``shard-000003.json.tmp-..``, ``shard-000003.qa.json.tmp-..``), None for the split's own files."""
    if name.startswith("shard-") and name[6:12].isdigit():
        return int(name[6:12])
    return None


def sweep_temporaries(fs, root: str, now: float | None = None) -> list[str]:
    """Remove what killed builds left half-written (``*.tmp-*``), except the files of shards whose
    lease is live; a temporary of the split's own files (manifest, plan) only once it is older than
    the lease TTL, as a live driver may be writing it."""
    from .lease import TTL_S

    now = time.time() if now is None else now
    swept, live = [], {}
    for d in (root, f"{root}/{RECORDS_DIR}"):
        if not fs.exists(d):
            continue
        for info in fs.ls(d, detail=True):
            name = info["name"].rsplit("/", 1)[-1]
            if TMP_MARK not in name:
                continue
            index = _shard_of_temporary(name)
            if index is not None:
                if index not in live:
                    live[index] = lease_is_live(read_lease(fs, root, index), now)
                if live[index]:
                    continue
            else:
                try:
                    age = now - fs.modified(info["name"]).timestamp()
                except (NotImplementedError, AttributeError):  # a store that keeps no times
                    age = TTL_S
                if age < TTL_S:
                    continue
            fs.rm(info["name"])
            swept.append(info["name"])
    return swept


def record_is_done(fs, root: str, plan: BuildPlan, index: int, rec: dict | None) -> bool:
    """The record is for this recipe and the plan's model ids, and its tar has its size."""
    return (rec is not None and rec.get("recipe_hash") == plan.recipe.hash
            and rec.get("planned_ids") == plan.shard_ids(index) and record_is_valid(fs, root, rec))


def load_records(fs, root: str, plan: BuildPlan) -> tuple[dict[int, dict], dict[int, dict]]:
    """(records of the shards done for this plan, records of this recipe that the plan has since
    changed, whose tar can still give the models it keeps), by shard index."""
    done, stale = {}, {}
    for i in range(len(plan.shards)):
        rec = read_record(fs, root, i)
        if record_is_done(fs, root, plan, i, rec):
            done[i] = rec
        elif rec is not None and rec.get("recipe_hash") == plan.recipe.hash and record_is_valid(fs, root, rec):
            stale[i] = rec
    return done, stale


def shard_entry(rec: dict) -> dict:
    """A shard's line in the manifest: what a reader needs to find and check it, nothing per view."""
    return {**rec["shard"], "failed": [f["model_id"] for f in rec["failures"]]}


class Manifest:
    """``manifest.json`` and ``failures.jsonl`` of one build, kept from the shard records.

    ``add`` costs O(models of the shard); ``flush`` writes both files (atomically) when ``every``
    shards were added or ``MANIFEST_EVERY_S`` seconds passed since the last write, or when forced.
    """

    def __init__(self, fs, root: str, plan: BuildPlan, recipe_text: str):
        self.fs, self.root, self.plan = fs, root, plan
        self.head = {"schema": MANIFEST_SCHEMA, "recipe": recipe_text,
                     "recipe_parsed": plan.recipe.model_dump(mode="json"), "recipe_hash": plan.recipe.hash,
                     "listing_hash": plan.listing, "versions": _versions(), "shards_planned": len(plan.shards)}
        self.entries: dict[int, dict] = {}
        self.failures: dict[int, list[dict]] = {}
        self.figures: dict[int, tuple[int, int, dict]] = {}  # index -> (models, views, stage seconds)
        self.every = max(MANIFEST_EVERY_SHARDS_MIN, len(plan.shards) // MANIFEST_WRITES)
        self.unwritten = 0
        self.written_at = 0.0

    def add(self, index: int, rec: dict) -> None:
        self.entries[index] = shard_entry(rec)
        self.failures[index] = [{**f, "shard": index} for f in rec["failures"]]
        stages: dict[str, float] = {}
        views = 0
        for m in rec["models"].values():
            views += m["views"]
            for stage, s in m["stage_seconds"].items():
                stages[stage] = stages.get(stage, 0.0) + s
        self.figures[index] = (len(rec["shard"]["model_ids"]), views, stages)
        self.unwritten += 1

    def to_dict(self) -> dict:
        stage_totals: dict[str, float] = {}
        models = views = 0
        for n, v, stages in self.figures.values():
            models += n
            views += v
            for stage, s in stages.items():
                stage_totals[stage] = stage_totals.get(stage, 0.0) + s
        failed = sum(len(f) for f in self.failures.values())
        return {**self.head, "shards": [self.entries[i] for i in sorted(self.entries)],
                "totals": {"shards": len(self.entries), "models": models, "failed": failed, "views": views,
                           "stage_seconds": stage_totals},
                "complete": len(self.entries) == len(self.plan.shards)}

    def failure_list(self) -> list[dict]:
        """The build's failures in shard order: the lines of ``failures.jsonl``."""
        return [f for i in sorted(self.failures) for f in self.failures[i]]

    def flush(self, force: bool = False) -> bool:
        now = time.monotonic()
        if not force and self.unwritten < self.every and now - self.written_at < MANIFEST_EVERY_S:
            return False
        write_atomic(self.fs, f"{self.root}/{MANIFEST}", json.dumps(self.to_dict(), separators=(",", ":")).encode())
        lines = [json.dumps(f) + "\n" for f in self.failure_list()]
        write_atomic(self.fs, f"{self.root}/{FAILURES}", "".join(lines).encode())
        self.unwritten, self.written_at = 0, now
        return True


def _check_recipe(fs, root: str, recipe: Recipe, overwrite: bool) -> None:
    path = f"{root}/{MANIFEST}"
    old = _read_json(fs, path) if fs.exists(path) else None
    if old is None and fs.exists(f"{root}/{PLAN_FILE}"):  # a driver that died before its first manifest
        old = _read_json(fs, f"{root}/{PLAN_FILE}")
    if old is None or old.get("recipe_hash") == recipe.hash:
        return
    if not overwrite:
        if old.get("schema") == "wireframe100k.manifest/1":
            raise BuildError(f"{path} was written by an older builder (manifest/1, whose recipe hash "
                             "included data paths and whose shards are known by position); pass "
                             "--overwrite to rebuild it (its shards stay readable by the loader as they are)")
        raise BuildError(f"{path} was built from another recipe (hash {old.get('recipe_hash', '?')[:12]}, "
                         f"now {recipe.hash[:12]}); pass --overwrite to rebuild it from this recipe")
    log.warning("--overwrite: removing the split built from recipe %s", old.get("recipe_hash", "?")[:12])
    for p in fs.ls(root, detail=False):
        name = p.rsplit("/", 1)[-1]
        if name.startswith("shard-") or name in (MANIFEST, FAILURES, RECORDS_DIR, PLAN_FILE):
            fs.rm(p, recursive=True)


def make_plan(fs, root: str, recipe: Recipe, allow_replan: bool = False) -> tuple[BuildPlan, PlanChange | None]:
    """The plan of this build: the stored one when the listing is unchanged, a fresh cut when there
    is none, else (``allow_replan``) the stored one brought up to the listing; written to the split.
    A changed listing without ``allow_replan`` is a ``BuildError`` saying what changed."""
    from ..cad import list_models

    selection = None
    if recipe.source.select is not None:  # ABC models chosen from a survey (docs/abc.md)
        from ..corpus.select import selected_specs

        specs, selection = selected_specs(recipe)
    else:
        specs = list_models(recipe.source)
    if not specs:
        raise BuildError(f"the recipe's source ({recipe.source.kind}) lists no models")
    plan, change = _fit_plan(fs, root, recipe, specs, allow_replan)
    plan.selection = selection
    return plan, change


def _fit_plan(fs, root: str, recipe: Recipe, specs: list, allow_replan: bool) -> tuple[BuildPlan, PlanChange | None]:
    """``make_plan`` for the source's listing ``specs``."""
    check_model_ids([s.model_id for s in specs], where=recipe.source.path or recipe.source.kind)
    stored = read_plan(fs, root)
    if stored is None or stored.get("recipe_hash") != recipe.hash:
        plan = BuildPlan.cut(recipe, specs)
        write_plan(fs, root, plan)
        return plan, None
    plan, change = replan(recipe, stored, specs)
    if plan.listing == stored["listing_hash"]:
        return plan, None
    if not (change.added or change.removed):  # the same ids in another order: nothing moves
        write_plan(fs, root, plan)
        return plan, None
    if not allow_replan:
        raise BuildError(f"the source lists other models than this split's plan: {change.describe()}. "
                         "Pass --replan to rebuild exactly those shards (added models go to new "
                         "shards), or build into a new --out to start over", path=f"{root}/{PLAN_FILE}")
    log.warning("the source's listing changed: %s", change.describe())
    write_plan(fs, root, plan)
    return plan, change


def _transient_failures(rec: dict) -> frozenset[str]:
    return frozenset(f["model_id"] for f in rec["failures"] if f.get("kind", "error") in TRANSIENT_KINDS)


def select_jobs(plan: BuildPlan, records: dict[int, dict], out_url: str, threads: int,
                shards: list[int] | None = None, models: list[str] | None = None,
                stale: dict[int, dict] | None = None, busy: set[int] = frozenset(),
                retry_failed: bool = False, build_id: str = "") -> tuple[list, list]:
    """(jobs to run, indices skipped as done).

    A todo shard with a ``stale`` record (the plan changed its model ids) rebuilds only the
    models new to it and copies the others from its tar; ``retry_failed`` also reruns, in the
    done shards, exactly the models whose failure was transient. Shards in ``busy`` are left alone.
    """
    n = len(plan.shards)
    stale = stale or {}

    def job(i, only=None):
        return ShardJob(plan.recipe, i, plan.shards[i], out_url, threads, only, build_id)

    if shards is not None:
        bad = [i for i in shards if not 0 <= i < n]
        if bad:
            raise BuildError(f"--shards {bad}: this split has shards 0..{n - 1}")
        return [job(i) for i in sorted(set(shards)) if i not in busy], []
    if models is not None:
        where = plan.shard_of()
        unknown = [m for m in models if m not in where]
        if unknown:
            raise BuildError(f"--models: not in this recipe's source: {', '.join(unknown)}")
        by_shard: dict[int, set] = {}
        for m in models:
            by_shard.setdefault(where[m], set()).add(m)
        return [job(i, frozenset(ms)) for i, ms in sorted(by_shard.items()) if i not in busy], []
    jobs, skipped = [], []
    for i in range(n):
        if i in busy:
            continue
        if i in records:
            retry = _transient_failures(records[i]) if retry_failed else frozenset()
            if retry:
                jobs.append(job(i, retry))
            else:
                skipped.append(i)
        elif i in stale:
            jobs.append(job(i, frozenset(plan.shard_ids(i)) - set(stale[i]["planned_ids"])))
        else:
            jobs.append(job(i))
    return jobs, skipped


def build_split(recipe: Recipe, recipe_text: str, out_url: str, executor, threads: int,
                shards: list[int] | None = None, models: list[str] | None = None,
                overwrite: bool = False, show_progress: bool = True, replan: bool = False,
                retry_failed: bool = False) -> BuildSummary:
    """Build (or resume, or partly rebuild) the split of ``recipe`` into ``out_url``."""
    t0 = time.time()
    fs, root = fsspec.core.url_to_fs(out_url)
    root = root.rstrip("/")
    fs.makedirs(f"{root}/{RECORDS_DIR}", exist_ok=True)
    _check_recipe(fs, root, recipe, overwrite)
    for p in sweep_temporaries(fs, root):
        log.info("removed a temporary file left by an earlier build: %s", p)
    plan, change = make_plan(fs, root, recipe, allow_replan=replan)
    for name, data in (plan.selection.files() if plan.selection is not None else {}).items():
        write_atomic(fs, f"{root}/{name}", data)  # the selection and every rejection's reason
    records, stale = load_records(fs, root, plan)
    busy = {i for i in range(len(plan.shards)) if i not in records and lease_is_live(read_lease(fs, root, i))}
    for i in sorted(busy):
        log.warning("%s is being built by another build (live lease); left to it", shard_name(i))
    jobs, skipped = select_jobs(plan, records, out_url, threads, shards, models, stale, busy, retry_failed,
                                build_id=uuid.uuid4().hex)
    summary = BuildSummary(out=out_url, shards_skipped=skipped, shards_busy=sorted(busy), plan_change=change)
    manifest = Manifest(fs, root, plan, recipe_text)
    for i, rec in records.items():
        manifest.add(i, rec)
    manifest.flush(force=True)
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
            manifest.add(job.index, outcome)
            manifest.flush()
    finally:
        bar.close()
        manifest.flush(force=True)
    written = manifest.to_dict()  # what the forced flush just wrote
    if written["complete"]:
        remove_work_area(fs, root)
    write_datasheet(fs, root, plan, written, manifest.failure_list())
    summary.seconds = time.time() - t0
    return summary

