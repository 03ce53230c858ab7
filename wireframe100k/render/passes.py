"""From Blender's multilayer (multi-part) EXR of one render to our per-view arrays. numpy + OpenEXR.

Blender 5.0 writes a multilayer EXR as one part per pass: ``ViewLayer.Combined`` (RGBA, scene
linear Rec.709), ``ViewLayer.Depth`` (channel ``...Depth.Z``: camera-z of the first sample, 1e10
where the ray hit nothing) and ``ViewLayer.Object Index`` (channel ``...Object Index.X``: the object's
``pass_index`` of the first sample). The first sample is at the pixel centre, so depth and index
are not anti-aliased, while Combined is (pixel filter).

Face ids: a mesh with B-rep face ids is built as one Blender object per B-rep face, with pass index
``object_index + face id`` (the ground has 0), so the object index of the first sample is the face
seen at the pixel centre, exactly as the depth. (An AOV would not do: Cycles accumulates AOVs over
all samples, filter-jittered, so a pixel on a face boundary would average two ids.)
"""

from __future__ import annotations

import re

import numpy as np

from ..errors import RenderError

# Cycles writes 1e10 for background depth; anything this far is "nothing hit".
NO_HIT_DEPTH = 1e9


def linear_to_srgb8(rgb: np.ndarray) -> np.ndarray:
    """Scene-linear RGB (H, W, 3) -> 8-bit sRGB (H, W, 3) uint8: clip to [0, 1], the sRGB curve
    (IEC 61966-2-1, what Blender's 'Standard' view transform applies), round to nearest."""
    x = np.clip(np.nan_to_num(np.asarray(rgb, dtype=np.float64), nan=0.0), 0.0, 1.0)
    s = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)
    return np.round(s * 255.0).astype(np.uint8)


def _find(parts: dict, suffix: str, path) -> np.ndarray:
    for name, arr in parts.items():
        if name.endswith(suffix):
            return arr
    raise RenderError(f"render output has no '{suffix}' pass (has {sorted(parts)})", path=path)


def read_passes(path, object_index: int = 1) -> dict:
    """``rgb`` (H, W, 3) uint8 sRGB, ``depth`` (H, W) float32 (camera z in m, 0 where nothing was
    hit), ``fg`` (H, W) bool (pixels whose first hit is the object: pass index >= ``object_index``),
    ``face`` (H, W) int32 (pass index - ``object_index`` on ``fg``, -1 elsewhere: the B-rep face id
    where the object is built one object per face), and Cycles' own timings from the header,
    ``cycles_sync`` and ``cycles_render`` (seconds, 0 if absent).
    """
    import OpenEXR

    try:
        with OpenEXR.File(str(path)) as f:
            header = dict(f.header())  # the header view does not outlive the file
            parts = {name: np.asarray(ch.pixels) for p in f.parts for name, ch in p.channels.items()}
    except Exception as e:  # OpenEXR raises bare RuntimeErrors
        raise RenderError(f"cannot read Blender's render output ({e})", path=path) from None
    combined = _find(parts, "Combined", path)
    depth = _find(parts, "Depth.Z", path).astype(np.float32)
    index = _find(parts, "Object Index.X", path)
    depth = np.where(np.isfinite(depth) & (depth > 0) & (depth < NO_HIT_DEPTH), depth, 0.0)
    index = np.rint(index).astype(np.int64)
    fg = index >= object_index
    out = {"rgb": linear_to_srgb8(combined[..., :3]), "depth": depth.astype(np.float32), "fg": fg,
           "face": np.where(fg, index - object_index, -1).astype(np.int32)}
    for key, name in (("cycles_sync", "synchronization_time"), ("cycles_render", "render_time")):
        value = next((v for k, v in header.items() if k.startswith("cycles.") and k.endswith(name)), None)
        out[key] = parse_blender_time(value) if isinstance(value, str) else 0.0
    return out


def parse_blender_time(text: str) -> float:
    """Seconds of a Blender time stamp: ``SS.ss``, ``MM:SS.ss`` or ``HH:MM:SS.ss``."""
    if not re.fullmatch(r"\d+(:\d+){0,2}(\.\d+)?", text.strip()):
        raise ValueError(f"not a Blender time: {text!r}")
    seconds = 0.0
    for field in text.strip().split(":"):
        seconds = seconds * 60.0 + float(field)
    return seconds
