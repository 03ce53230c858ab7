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
    model_id: str
    stage: str
    error_type: str
    message: str

    def to_dict(self) -> dict:
        return {"model_id": self.model_id, "stage": self.stage, "error_type": self.error_type,
                "message": self.message}


@dataclass
class ModelResult:
    model_id: str
    model_dir: Path | None
    stage_seconds: dict[str, float] = field(default_factory=dict)
    views: int = 0
    qa: dict = field(default_factory=dict)
    failure: ModelFailure | None = None

    @property
    def ok(self) -> bool:
        return self.failure is None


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


def build_model(spec, recipe: Recipe, model_dir: Path, worker) -> ModelResult:
    """Build one model (``spec``: a ``cad.ModelSpec``) into ``model_dir`` with a ``RenderWorker``.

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
            cad = load_model(spec, recipe.cad, workdir=model_dir.parent)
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
        result.failure = ModelFailure(spec.model_id, e.stage, type(err).__name__, message)
        shutil.rmtree(model_dir, ignore_errors=True)
        result.model_dir = None
    return result
