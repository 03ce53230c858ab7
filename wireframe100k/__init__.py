"""Wireframe-100K builder: CAD -> curves -> renders -> curve masks -> shards -> loader -> model / fitting.

Stage packages (data flows one way, top to bottom):

- ``curves``  parametric curve primitives and ``curves.json`` (numpy only; every stage uses them)
- ``cad``     STEP / ABC readers, procedural parts, normalisation, triangulation (the only OCP user)
- ``scene``   seeded scene and camera sampling (numpy only)
- ``render``  Blender renders of RGB, depth and object mask (the only ``bpy`` user)
- ``raster``  occlusion-aware curve instance masks and label QA
- ``build``   recipes to shards: pipeline, executors (local, Ray, Slurm), verify, status, export
- ``data``    the dataset loader for training code
- ``model``   the thin curve-grounding model
- ``fit``, ``eval``  curve fitting from masks and ABC-NEF-protocol evaluation

Shared plain-numpy modules: ``cameras`` (OpenCV pinhole cameras), ``layout`` (the files of a model),
``recipe`` (the recipe schema and per-model seeding), ``errors``.
"""

__version__ = "0.1.0"
