"""Our Combined -> sRGB conversion is exactly what Blender writes with the 'Standard' view."""

from __future__ import annotations

import subprocess
import sys

import pytest

pytestmark = pytest.mark.slow

SCRIPT = r"""
import sys, bpy, numpy as np, cv2
from wireframe100k.render.passes import read_passes
out = sys.argv[1]
bpy.ops.wm.read_factory_settings(use_empty=False)  # the default cube, light and camera
s = bpy.context.scene
s.render.engine, s.cycles.samples = "CYCLES", 2
s.render.resolution_x, s.render.resolution_y, s.render.threads_mode, s.render.threads = 48, 32, "FIXED", 1
s.view_settings.view_transform, s.view_settings.look, s.render.dither_intensity = "Standard", "None", 0.0
s.view_layers[0].use_pass_z = s.view_layers[0].use_pass_object_index = True
s.render.use_file_extension, s.render.use_compositing = False, False
im = s.render.image_settings
im.media_type, im.color_depth = "MULTI_LAYER_IMAGE", "32"
s.render.filepath = out + "/r.exr"
bpy.ops.render.render(write_still=True)
im.media_type, im.file_format, im.color_depth, im.color_mode = "IMAGE", "PNG", "8", "RGB"
bpy.data.images["Render Result"].save_render(out + "/r.png", scene=s)
ours = read_passes(out + "/r.exr", 0)["rgb"].astype(int)
theirs = cv2.cvtColor(cv2.imread(out + "/r.png"), cv2.COLOR_BGR2RGB).astype(int)
print("MAXDIFF", np.abs(ours - theirs).max(), "STD", theirs.std())
"""


def test_srgb_conversion_matches_blender_standard_view(tmp_path):
    pytest.importorskip("bpy")
    r = subprocess.run([sys.executable, "-c", SCRIPT, str(tmp_path)], capture_output=True, text=True,
                       timeout=300)
    line = next((ln for ln in r.stdout.splitlines() if ln.startswith("MAXDIFF")), None)
    assert line is not None, r.stdout[-2000:] + r.stderr[-2000:]
    _, maxdiff, _, std = line.split()
    assert int(maxdiff) == 0 and float(std) > 5
