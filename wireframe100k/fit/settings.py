"""Every setting of the curve fitting, with its default (one frozen dataclass).

Distances marked ``_px`` are in *pixel footprints*: the world size of one pixel at the object, i.e.
the median over all lifted points of z / f (camera depth over focal length, metres). Expressing the
thresholds this way makes them independent of resolution, focal length and camera distance; at the
default 512 px, 40 deg field of view and 1.5-3.5 m it is 2-5 mm. Two are measured in an image and
are plain pixels: ``depth_window_px`` and ``consistency_px``. The reasons for the defaults, with
measurements: docs/fit_eval.md.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace


@dataclass(frozen=True)
class FitSettings:
    # --- lifting (fit.lift) -----------------------------------------------------------------
    use_fg: bool = False                # lift only object (fg) pixels, not ground ones next to it
    depth_window_px: int = 1            # radius (pixels) of the nearest-surface window
    depth_jump_px: float = 3.0          # a lift deeper than the window's nearest surface by more
    depth_jump_m: float = 2e-3          # than this many footprints + metres is behind an edge
    max_slope: float = 2.0              # footprints of depth change per pixel: steeper is grazing
    consistency_px: float = 3.0         # image pixels: a lift projected this near the instance's
                                        # pixels in another view votes for it, farther against
    min_view_keep: float = 0.5          # a view keeping fewer of an instance's lifts is dropped for it
    voxel_px: float = 1.0               # lifts are averaged on a voxel grid of this size
    min_points: int = 6                 # instances with fewer voxel points are not fitted (12 lost
                                        # small curves at the far default cameras: docs/fit_eval.md)
    # --- initialisation (fit.init) ----------------------------------------------------------
    ransac_iterations: int = 200
    inlier_px: float = 2.0              # RANSAC inlier distance
    max_bezier_segments: int = 8
    closed_gap_deg: float = 30.0        # an ellipse whose points leave no larger gap is closed
    type_noise_px: float = 1.0          # noise floor of the type selection (BIC with a floored MSE)
    circle_tolerance: float = 0.03      # an ellipse with (a - b) / a below this becomes a circle
    # --- joint refinement (fit.refine) ------------------------------------------------------
    iterations: int = 300
    lr: float = 1e-3                    # Adam, on parameters in metres (and radians for arcs)
    lr_final: float = 1e-4              # cosine decay to this by the last iteration (= lr: constant)
    samples_per_curve: int = 64         # polyline vertices per curve in the losses
    max_points_per_curve: int = 512     # 3D targets per curve (voxel points, evenly subsampled)
    max_pixels_per_view: int = 128      # 2D targets per curve and view (evenly subsampled)
    robust_px: float = 2.0              # pseudo-Huber scale of every distance term
    w_points: float = 0.05              # 3D: lifted points -> curve (small: lifts are biased, masks not)
    w_cover: float = 0.05               # 3D: curve -> lifted points
    w_mask: float = 1.0                 # 2D: mask pixels -> projected curve
    w_mask_cover: float = 1.0           # 2D: visible projected curve -> mask pixels
    assign_every: int = 4               # iterations between nearest-neighbour assignments (no grad)
    visibility_every: int = 10          # iterations between visibility updates of curve samples
    visibility_tolerance_px: float = 3.0  # depth slack of the visibility tests (lifting, refinement)
    w_snap: float = 1.0                 # endpoint snapping
    snap_px: float = 2.0                # endpoints of different curves closer than this snap
    w_manhattan: float = 0.5            # conditional Manhattan term
    manhattan_deg: float = 5.0          # directions within this of parallel / orthogonal
    manhattan_world_axes: bool = True   # the world axes take part as fixed directions
    threads: int = 1                    # torch threads while refining: the ops are small, and more
                                        # threads only contend (several times slower on 2 busy cores)
    snap_final: bool = True             # merge snapped line / Bezier endpoints exactly at the end
    # --- instances ---------------------------------------------------------------------------
    min_score: float = 0.0              # predicted instances scored below this are not fitted
    seed: int = 0                       # RANSAC stream: recipe.model_rng(seed, model_id, "fit")

    def with_(self, **kw) -> FitSettings:
        return replace(self, **kw)

    def to_dict(self) -> dict:
        return asdict(self)
