"""Errors a user can act on. The CLI prints them as one line and exits non-zero, never a traceback.

Each names the stage and, where there is one, the file: ``[cad] part.step: no solids or shells``.
"""

from __future__ import annotations


class WireframeError(Exception):
    """Base of every error that is the input's fault rather than the program's."""

    stage = "wireframe100k"

    def __init__(self, message: str, *, path=None, stage: str | None = None):
        self.message = message
        self.path = None if path is None else str(path)
        if stage is not None:
            self.stage = stage
        super().__init__(str(self))

    def __str__(self) -> str:
        where = f"{self.path}: " if self.path else ""
        return f"[{self.stage}] {where}{self.message}"

    def __reduce__(self):  # keep path and stage across process boundaries (pools, Ray)
        return (_rebuild, (type(self), self.message, self.path, self.stage))


def _rebuild(cls, message, path, stage):
    return cls(message, path=path, stage=stage)


class RecipeError(WireframeError):
    stage = "recipe"

    def __init__(self, message: str, *, path=None, stage: str | None = None):
        super().__init__(message, path=path, stage=stage)


class CadError(WireframeError):
    """A CAD input (STEP, features YAML, mesh) cannot be read or has nothing to use."""

    stage = "cad"


class RenderError(WireframeError):
    stage = "render"


class MaskError(WireframeError):
    stage = "masks"


class BuildError(WireframeError):
    stage = "build"


class DataError(WireframeError):
    """A shard or member the loader cannot read."""

    stage = "data"
