"""Our OpenCV K (pixel centres at integers) <-> Blender camera settings, exactly. numpy only.

Blender / Cycles (perspective, ``sensor_fit='HORIZONTAL'``): the image plane at unit distance spans
``sensor_width / lens`` across the W pixels, so fx = lens * W / sensor_width; pixel ``i`` covers
[i, i + 1) of the raster, its centre is at i + 0.5, and the window is offset by ``shift_x * W``
pixels right and ``shift_y * W * pax / pay`` pixel rows up (shift is in units of the fitted side).
Non-square pixels (fx != fy) come from the pixel aspect: fy = fx * pax / pay. Raster rows count
upward and image rows downward, so with our centres at integers:

    cx = (W - 1) / 2 - shift_x * W
    cy = (H - 1) / 2 + shift_y * W * pax / pay

(Cycles' depth and index passes take the first sample, which is at the pixel centre.)
"""

from __future__ import annotations

import numpy as np

SENSOR_WIDTH_MM = 36.0


def blender_camera_params(K, width: int, height: int) -> dict:
    """Blender settings for intrinsics ``K`` (3, 3) at ``width`` x ``height``: ``lens`` (mm),
    ``sensor_width`` (mm), ``sensor_fit``, ``shift_x``, ``shift_y``, ``pixel_aspect_x``,
    ``pixel_aspect_y`` (both >= 1, as Blender requires)."""
    K = np.asarray(K, dtype=np.float64)
    fx, fy, cx, cy, skew = K[0, 0], K[1, 1], K[0, 2], K[1, 2], K[0, 1]
    if not (fx > 0 and fy > 0) or abs(skew) > 1e-9 * fx or K[1, 0] or K[2, 0] or K[2, 1] or K[2, 2] != 1:
        raise ValueError(f"K must be [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] with fx, fy > 0, got {K.tolist()}")
    # fy = fx * pax / pay; Blender wants both aspects >= 1. Equal up to rounding means square.
    if abs(fy - fx) <= 1e-9 * fx:
        pax = pay = 1.0
    else:
        pax, pay = (fy / fx, 1.0) if fy >= fx else (1.0, fx / fy)
    return {"lens": fx * SENSOR_WIDTH_MM / width, "sensor_width": SENSOR_WIDTH_MM,
            "sensor_fit": "HORIZONTAL",
            "shift_x": ((width - 1) / 2.0 - cx) / width,
            "shift_y": (cy - (height - 1) / 2.0) * pay / (pax * width),
            "pixel_aspect_x": pax, "pixel_aspect_y": pay}


def intrinsics_from_blender(params: dict, width: int, height: int) -> np.ndarray:
    """K (3, 3) of Blender camera settings (as ``blender_camera_params`` returns; horizontal fit)."""
    if params.get("sensor_fit", "HORIZONTAL") != "HORIZONTAL":
        raise ValueError("only sensor_fit='HORIZONTAL' is supported")
    pax, pay = params.get("pixel_aspect_x", 1.0), params.get("pixel_aspect_y", 1.0)
    fx = params["lens"] * width / params["sensor_width"]
    fy = fx * pax / pay
    cx = (width - 1) / 2.0 - params["shift_x"] * width
    cy = (height - 1) / 2.0 + params["shift_y"] * width * pax / pay
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
