"""CAD models in: STEP / B-rep reading, ABC features, procedural parts, normalisation, meshes.

The only package that imports OCP and cadquery, and only when a model is loaded (listing models
and writing meshes need neither). Public API:

- ``ModelSpec``, ``spec_from_input(text, mesh=None)``, ``list_models(source)`` (``spec``);
- ``load_model(spec, cad, workdir=None) -> CadModel`` (``load``);
- ``write_mesh_ply(mesh, path)`` (``mesh``).
"""

from .load import CadModel, load_model
from .mesh import write_mesh_ply
from .spec import ModelSpec, list_models, spec_from_input

__all__ = ["CadModel", "ModelSpec", "list_models", "load_model", "spec_from_input", "write_mesh_ply"]
