"""One model through every stage: source, curves, scene, render, masks, QA.

The result is an unpacked model folder (docs/format.md section 3). A failure at any stage is caught
here and returned as a ``ModelFailure`` naming the stage, so a build goes on with the next model.
Stage timings are returned for the manifest.
"""

from __future__ import annotations

import logging
import shutil
import time
import traceback
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import WireframeError
from ..layout import CURVES_FILE, MESH_FILE
from ..recipe import Recipe

log = logging.getLogger(__name__)

STAGES = ("source", "curves", "scene", "render", "masks", "qa", "pack")


@dataclass
class ModelFailure:
    """``kind``: "error" (the input's fault), or a transient "crashed" / "died" / "timeout" (a
    child process lost; ``errors.TRANSIENT_KINDS``). ``first_try``: how the first of two tries
    ended, when the model was retried."""

    model_id: str
    stage: str
    error_type: str
    message: str
    kind: str = "error"
    first_try: str | None = None

    def to_dict(self) -> dict:
        out = {"model_id": self.model_id, "stage": self.stage, "error_type": self.error_type,
               "kind": self.kind, "message": self.message}
        if self.first_try is not None:
            out["first_try"] = self.first_try
        return out


@dataclass
class ModelResult:
    model_id: str
    model_dir: Path | None
    stage_seconds: dict[str, float] = field(default_factory=dict)
    views: int = 0
    qa: dict = field(default_factory=dict)
    failure: ModelFailure | None = None
    attempts: int = 1
    flags: dict = field(default_factory=dict)  # e.g. {"unmeshed_faces": 2} (cad.unmeshed_faces: flag)

    @property
    def ok(self) -> bool:
        return self.failure is None

    def summary(self) -> dict:
        """The model's entry in its shard record: stage seconds, views, and what is unusual."""
        out = {"stage_seconds": self.stage_seconds, "views": self.views}
        if self.attempts > 1:
            out["attempts"] = self.attempts
        return {**out, **self.flags}


class _StageError(Exception):
    def __init__(self, stage: str, error: BaseException):
        self.stage, self.error = stage, error


@contextmanager
def _stage(name: str, times: dict):
    t0 = time.perf_counter()
    try:
        yield
    except Exception as e:  # a model's failure, whatever it is, must not end the build
        raise _StageError(name, e) from e
    finally:
        times[name] = times.get(name, 0.0) + time.perf_counter() - t0


def build_model(spec, recipe: Recipe, model_dir: Path, worker, cad_worker=None) -> ModelResult:
    """Build one model (``spec``: a ``cad.ModelSpec``) into ``model_dir`` with a ``RenderWorker``,
    and its CAD stage in ``cad_worker`` (a ``cad.worker.CadWorker``; None: in this process).

    ``model_dir`` is created empty; on failure it is removed and the failure returned.
    """
    from ..cad import load_model, write_mesh_ply
    from ..raster import write_model_masks
    from ..raster.qa import qa_model
    from ..scene import sample_scene

    times: dict[str, float] = {}
    model_dir = Path(model_dir)
    if model_dir.exists():
        shutil.rmtree(model_dir)
    model_dir.mkdir(parents=True)
    result = ModelResult(model_id=spec.model_id, model_dir=model_dir, stage_seconds=times)
    try:
        with _stage("source", times):
            if cad_worker is None:
                cad = load_model(spec, recipe.cad, workdir=model_dir.parent)
            else:
                cad = cad_worker.load(spec, recipe.cad, workdir=model_dir.parent)
            if cad.curves.source.get("unmeshed_faces"):
                result.flags["unmeshed_faces"] = cad.curves.source["unmeshed_faces"]
        with _stage("curves", times):
            cad.curves.save(model_dir / CURVES_FILE)
            write_mesh_ply(cad.mesh, model_dir / MESH_FILE)
        with _stage("scene", times):
            scene = sample_scene(recipe, spec.model_id, cad.mesh.bounds)
        with _stage("render", times):
            worker.render(model_dir / MESH_FILE, scene, model_dir)
        with _stage("masks", times):
            write_model_masks(model_dir, recipe.masks)
        with _stage("qa", times):
            result.qa = qa_model(model_dir, recipe.masks)
        result.views = len(scene["cameras"])
    except _StageError as e:
        err = e.error
        message = str(err) if isinstance(err, WireframeError) else f"{type(err).__name__}: {err}"
        if not isinstance(err, WireframeError):
            log.debug("model %s failed at %s:\n%s", spec.model_id, e.stage,
                      "".join(traceback.format_exception(err)))
        result.failure = ModelFailure(spec.model_id, e.stage, type(err).__name__, message,
                                      kind=getattr(err, "kind", "error"))
        shutil.rmtree(model_dir, ignore_errors=True)
        result.model_dir = None
    return result
