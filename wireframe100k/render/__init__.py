"""Rendering with Blender (the only package that imports ``bpy``).

``RenderWorker`` (``wireframe100k.render.worker``) runs Blender in a child process; importing this
package never imports bpy, so the rest of the project works without it, and a missing bpy is a
``RenderError`` only when a render is attempted. ``camera`` (K <-> Blender camera) and ``passes``
(EXR passes -> RGB, depth, mask) are plain numpy.
"""

from .camera import blender_camera_params, intrinsics_from_blender
from .worker import RenderWorker

__all__ = ["RenderWorker", "blender_camera_params", "intrinsics_from_blender"]
