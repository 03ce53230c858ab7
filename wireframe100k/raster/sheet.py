"""Contact sheet of one model: every view's RGB with its curve masks overlaid (one colour per curve
id, the same in every view) and their 2D polylines as white lines where the view has them, beside a
3D plot of the model's curves coloured by type."""

from __future__ import annotations

import colorsys
import math

import cv2
import numpy as np

# 3D plot colours by curve type (matplotlib's tab10 blue, orange, green)
TYPE_COLORS = {"line": "#1f77b4", "ellipse": "#ff7f0e", "bezier": "#2ca02c"}
_GOLDEN = 0.6180339887498949


def curve_color(curve_id: int) -> tuple[int, int, int]:
    """A stable, saturated RGB colour (uint8 triple) for a curve id: hues spread by the golden
    ratio, so ids that are close get distant hues; the same id gets the same colour everywhere."""
    h = (int(curve_id) * _GOLDEN) % 1.0
    v = 1.0 if int(curve_id) % 2 == 0 else 0.8
    r, g, b = colorsys.hsv_to_rgb(h, 0.95, v)
    return int(round(255 * r)), int(round(255 * g)), int(round(255 * b))


def overlay(rgb: np.ndarray, yx: np.ndarray, ids: np.ndarray, dim: float = 0.55) -> np.ndarray:
    """The view's RGB (H, W, 3) uint8, dimmed by ``dim``, with curve pixels painted in their colour
    (where curves share a pixel, the larger id is painted last)."""
    out = (np.asarray(rgb, dtype=np.float32) * dim).astype(np.uint8)
    if len(ids):
        uniq, inv = np.unique(np.asarray(ids), return_inverse=True)
        lut = np.array([curve_color(c) for c in uniq], dtype=np.uint8)
        out[yx[:, 0], yx[:, 1]] = lut[inv]
    return out


def _thumb(img: np.ndarray, size: int, label: str, curves2d=None) -> np.ndarray:
    h, w = img.shape[:2]
    s = size / max(h, w)
    t = cv2.resize(img, (max(1, round(w * s)), max(1, round(h * s))),
                   interpolation=cv2.INTER_AREA if s < 1 else cv2.INTER_NEAREST)
    canvas = np.full((size, size, 3), 24, np.uint8)
    canvas[:t.shape[0], :t.shape[1]] = t
    if curves2d:
        draw_polylines(canvas, curves2d, s)
    cv2.putText(canvas, label, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1, cv2.LINE_AA)
    return canvas


def draw_polylines(canvas: np.ndarray, curves2d: dict, scale: float) -> None:
    """Draw the 2D curve polylines ({id: [(n, 2) pixel x, y]}) of a view on ``canvas`` (its
    image scaled by ``scale``), 1 px white anti-aliased lines at subpixel precision (pixel centres
    at integers, as the polylines)."""
    shift = 4  # cv2 fixed point: 1/16 px
    for pieces in curves2d.values():
        for p in pieces:
            q = np.round(((np.asarray(p, np.float64) + 0.5) * scale - 0.5) * (1 << shift)).astype(np.int32)
            cv2.polylines(canvas, [q.reshape(-1, 1, 2)], False, (255, 255, 255), 1, cv2.LINE_AA, shift)


def view_grid(model, thumb: int = 256, cols: int | None = None) -> np.ndarray:
    """All views of a decoded model (``ModelData``) as one RGB grid image."""
    n = len(model.views)
    cols = cols or max(1, math.ceil(math.sqrt(n * 1.6)))
    rows = max(1, math.ceil(n / cols))
    grid = np.full((rows * thumb, cols * thumb, 3), 12, np.uint8)
    for k, v in enumerate(model.views):
        label = f"v{v.index:03d}  {len(np.unique(v.ids))} curves"
        r, c = divmod(k, cols)
        tile = _thumb(overlay(v.rgb, v.yx, v.ids), thumb, label, v.curves2d)
        grid[r * thumb:(r + 1) * thumb, c * thumb:(c + 1) * thumb] = tile
    return grid


def contact_sheet(model, thumb: int = 256, cols: int | None = None) -> np.ndarray:
    """RGB image (H, W, 3) uint8: the view grid, and a 3D plot of the curves coloured by type
    (sharp curves solid, others dashed) on the right."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    grid = view_grid(model, thumb, cols)
    dpi = 100
    gh, gw = grid.shape[:2]
    side = max(gh, 600)
    fig = Figure(figsize=((gw + side) / dpi, side / dpi), dpi=dpi)
    canvas = FigureCanvasAgg(fig)
    ax_img = fig.add_axes([0, 0, gw / (gw + side), 1])
    ax_img.imshow(grid, interpolation="nearest", extent=(0, gw, gh, 0))
    ax_img.set_xlim(0, gw)
    ax_img.set_ylim(side, 0)  # the grid at the top when the plot is taller
    ax_img.axis("off")
    ax = fig.add_axes([gw / (gw + side) + 0.01, 0.05, side / (gw + side) - 0.02, 0.88], projection="3d")
    curves = model.curves.curves
    for c in curves:
        p = c.points(np.linspace(*c.domain(), 128 if c.type != "line" else 2))
        ax.plot(p[:, 0], p[:, 1], p[:, 2], color=TYPE_COLORS[c.type], lw=1.2 if c.sharp else 0.7,
                ls="-" if c.sharp else "--")
    if curves:
        pts = np.concatenate([c.bbox() for c in curves])
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        ctr, half = (lo + hi) / 2, max(float((hi - lo).max()) / 2, 1e-9)
        ax.set_xlim(ctr[0] - half, ctr[0] + half)
        ax.set_ylim(ctr[1] - half, ctr[1] + half)
        ax.set_zlim(ctr[2] - half, ctr[2] + half)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    counts = {t: sum(c.type == t for c in curves) for t in TYPE_COLORS}
    ax.legend(handles=[Line2D([], [], color=col, label=f"{t} ({counts[t]})") for t, col in TYPE_COLORS.items()]
              + [Line2D([], [], color="gray", ls="--", label="not sharp")], loc="upper left", fontsize=8)
    n_sharp = sum(c.sharp for c in curves)
    fig.suptitle(f"{model.model_id}: {len(model.views)} views, {len(curves)} curves ({n_sharp} sharp)",
                 x=(gw + side / 2) / (gw + side), y=0.98, fontsize=11)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()
