"""A recipe's ``source.select``: which surveyed ABC models a split takes, and why every other one not.

Deterministic from (recipe, survey table): candidates are the survey rows of the source's chunks,
one per model (its lowest part, the one the ``abc`` source builds); each gets the first reason
that rejects it, in the order of ``REASONS``; the survivors are taken in the order of
``recipe.model_seed(seed, "<model id>/select")`` (the hash that seeds the model's generators), a
duplicate of an earlier one or of a test object dropped, until ``count``.

Written beside the split (``selection_files``): ``selection.json`` (summary: counts by reason,
the survey's digest, the settings), ``selection_ids.txt`` (``ID PART`` a line, the selected
models: a valid ``source.ids_file``) and ``selection.tsv`` (every candidate: id, chunk, part,
status = ``selected`` or the reason, detail).
"""

from __future__ import annotations

import hashlib
import json
import logging
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..recipe import Recipe, SelectConfig, model_seed
from .dedupe import CurveSampler, is_duplicate, signature_key, signatures_match
from .errors import CorpusError
from .lists import id_list_path, read_id_list
from .survey import read_survey

log = logging.getLogger(__name__)

SCHEMA = "wireframe100k.selection/1"
REASONS = ("stat_unreadable", "no_step", "curves", "sharp", "parts", "curve_types", "side_ratio", "step_mb",
           "test_duplicate", "duplicate", "over_count")
FILES = ("selection.json", "selection_ids.txt", "selection.tsv")


@dataclass
class Selection:
    """The outcome: ``status[i]`` of candidate ``rows[i]`` is ``selected`` or a reason."""

    rows: list[dict]
    status: list[str]
    detail: list[str]
    settings: dict
    survey_sha256: str
    outside: dict = field(default_factory=dict)

    @property
    def selected(self) -> list[dict]:
        return [r for r, s in zip(self.rows, self.status) if s == "selected"]

    def counts(self) -> dict[str, int]:
        c = Counter(self.status)
        return {k: c[k] for k in ("selected", *REASONS) if c[k]}

    def summary(self) -> dict:
        ids = "".join(f"{r['model_id']} {r['part']}\n" for r in self.selected)
        return {"schema": SCHEMA, "candidates": len(self.rows), "counts": self.counts(),
                "not_candidates": self.outside, "survey_sha256": self.survey_sha256,
                "ids_sha256": hashlib.sha256(ids.encode()).hexdigest(), "settings": self.settings}

    def files(self) -> dict[str, bytes]:
        """The selection files by name (the builder writes them atomically beside the split)."""
        ids = "".join(f"{r['model_id']} {r['part']}\n" for r in self.selected)
        tsv = "model_id\tchunk\tpart\tstatus\tdetail\n" + "".join(
            f"{r['model_id']}\t{r['chunk']}\t{r['part']}\t{s}\t{d}\n"
            for r, s, d in zip(self.rows, self.status, self.detail))
        return {"selection.json": (json.dumps(self.summary(), indent=1) + "\n").encode(),
                "selection_ids.txt": ids.encode(), "selection.tsv": tsv.encode()}


def write_selection(selection: Selection, out: Path) -> None:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    for name, data in selection.files().items():
        tmp = out / f"{name}.tmp"
        tmp.write_bytes(data)
        tmp.replace(out / name)


def _digest(path: Path) -> str:
    h = hashlib.sha256()
    files = sorted(path.glob("chunk-*.parquet")) if path.is_dir() else [path]
    for f in files:
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def _outside(col: np.ndarray, bounds) -> np.ndarray:
    """Rows outside [lo, hi] (a missing value is outside)."""
    lo, hi = bounds
    v = np.asarray(col, dtype=np.float64)
    return ~((v >= lo) & (v <= hi))


def _filter_reasons(t: dict[str, np.ndarray], sel: SelectConfig) -> np.ndarray:
    """The first failing filter of every row ('' when all pass), vectorised."""
    n = len(t["model_id"])
    reason = np.full(n, "", dtype=object)

    def mark(name, fails):
        reason[(reason == "") & fails] = name

    mark("stat_unreadable", t["error"] != None)  # noqa: E711 (elementwise over an object array)
    if sel.needs_step:
        mark("no_step", t["step_bytes"] == None)  # noqa: E711
    if sel.curves is not None:
        mark("curves", _outside(t["n_edges"], sel.curves))
    if sel.sharp is not None:
        mark("sharp", _outside(t["n_sharp"], sel.sharp))
    if sel.parts is not None:
        mark("parts", _outside(t["n_parts"], sel.parts))
    if sel.curve_types is not None:
        allowed = set(sel.curve_types)
        bad = np.array([bool(ct) and not set(ct.split(",")) <= allowed for ct in t["curve_types"]])
        mark("curve_types", bad)
    if sel.side_ratio is not None:
        mark("side_ratio", _outside(t["side_ratio"], sel.side_ratio))
    if sel.step_mb is not None:
        mb = np.array([np.nan if b is None else b / 1e6 for b in t["step_bytes"]])
        mark("step_mb", _outside(mb, sel.step_mb))
    return reason


def _test_objects(against: str) -> list[tuple[str, str | None]]:
    path = Path(against)
    return read_id_list(path if path.is_file() else id_list_path(against))


def select_models(recipe: Recipe, sampler: CurveSampler | None = None) -> Selection:
    """Run ``recipe.source.select`` over its survey (``CorpusError`` when fewer than ``count`` pass)."""
    sel, source = recipe.source.select, recipe.source
    if sel is None:
        raise CorpusError("the recipe's source has no 'select'", stage="select")
    survey_path = Path(sel.survey)
    table = read_survey(survey_path)
    cols = {name: np.array(table.column(name).to_pylist(), dtype=object) for name in table.column_names}
    chunks = set(source.chunks)
    in_chunks = np.array([not chunks or c in chunks for c in cols["chunk"]])
    # one candidate per model: its lowest part (the table is sorted by model id, then part)
    first = np.ones(len(in_chunks), dtype=bool)
    first[1:] = cols["model_id"][1:] != cols["model_id"][:-1]
    cand = np.flatnonzero(in_chunks & first)
    outside = {"rows_of_other_chunks": int((~in_chunks).sum()), "other_parts": int((in_chunks & ~first).sum())}
    t = {k: v[cand] for k, v in cols.items()}
    rows = [dict(zip(t, vals)) for vals in zip(*t.values())]
    reason = _filter_reasons(t, sel)
    detail = np.full(len(rows), "", dtype=object)
    root = Path(source.path)
    sampler = sampler or CurveSampler(sel.dedupe.samples)
    dd = sel.dedupe

    def samples(row):
        return sampler(root / row["chunk"] / row["model_id"], row["part"])

    # test objects: their survey rows, by (id, part)
    tests = []
    if dd.enabled and dd.against:
        by_key = {(r, p): i for i, (r, p) in enumerate(zip(cols["model_id"], cols["part"]))}
        first_part = {}
        for i, m in enumerate(cols["model_id"]):
            first_part.setdefault(m, i)
        missing = []
        for model_id, part in _test_objects(dd.against):
            i = by_key.get((model_id, part)) if part is not None else first_part.get(model_id)
            if i is None or cols["error"][i] is not None:
                missing.append(f"{model_id} {part or ''}".strip())
            else:
                tests.append({k: v[i] for k, v in cols.items()})
        if missing:
            raise CorpusError(f"{len(missing)} test object(s) of '{dd.against}' are not in the survey (survey "
                              f"their chunk too, e.g. chunk 0 for ABC-NEF): {', '.join(missing[:5])}",
                              path=survey_path, stage="select")
    tests_by_key: dict[tuple, list[dict]] = {}
    for r in tests:
        tests_by_key.setdefault(signature_key(r), []).append(r)

    # leakage first, over every candidate that passes the filters (few share a test object's signature)
    for i in range(len(rows)):
        if reason[i] == "" and tests_by_key:
            hit = _first_duplicate(rows[i], tests_by_key.get(signature_key(rows[i]), ()), dd, samples)
            if hit is not None:
                reason[i], detail[i] = "test_duplicate", hit
    order = sorted((i for i in range(len(rows)) if reason[i] == ""),
                   key=lambda i: (model_seed(recipe.seed, f"{rows[i]['model_id']}/select"), rows[i]["model_id"]))
    kept_by_key: dict[tuple, list[int]] = {}
    selected = 0
    for i in order:
        row = rows[i]
        if sel.count is not None and selected >= sel.count:
            reason[i] = "over_count"
            continue
        if dd.enabled:
            key = signature_key(row)
            if dd.within:
                hit = _first_duplicate(row, [rows[k] for k in kept_by_key.get(key, ())], dd, samples)
                if hit is not None:
                    reason[i] = "duplicate"
                    detail[i] = hit
                    continue
            kept_by_key.setdefault(key, []).append(i)
        reason[i] = "selected"
        selected += 1
    if sel.count is not None and selected < sel.count:
        c = Counter(reason)
        raise CorpusError(f"only {selected} of {len(rows)} candidate models pass, select.count is {sel.count} "
                          f"(rejected: {', '.join(f'{k} {v}' for k, v in sorted(c.items()) if k != 'selected')})",
                          path=survey_path, stage="select")
    return Selection(rows=rows, status=list(reason), detail=list(detail), settings=sel.model_dump(mode="json"),
                     survey_sha256=_digest(survey_path), outside=outside)


def _first_duplicate(row: dict, others, dd, samples) -> str | None:
    """``ID PART method distance`` of the first of ``others`` that ``row`` duplicates, else None."""
    for other in others:
        if not signatures_match(row, other, dd.side_tolerance):
            continue
        dup, method, d = is_duplicate(samples(row), samples(other), dd.chamfer_threshold)
        if dup:
            return f"{other['model_id']} {other['part']} {method}" + ("" if d is None else f" {d:.2e}")
    return None


def selected_specs(recipe: Recipe) -> tuple[list, Selection]:
    """The ``cad.ModelSpec`` of every selected model (its part), sorted by id, and the selection."""
    from ..cad.spec import abc_model_spec

    selection = select_models(recipe)
    root = Path(recipe.source.path)
    specs = [abc_model_spec(root / r["chunk"] / r["model_id"], r["part"]) for r in selection.selected]
    specs.sort(key=lambda s: s.model_id)
    if recipe.source.limit is not None:
        specs = specs[: recipe.source.limit]
    return specs, selection
