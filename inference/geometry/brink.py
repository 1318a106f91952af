"""Where the floor ends in a drop: a region of interest for a descending flight, from depth alone.

A descending flight seen from robot height shows little more than its brink, which an RGB
detector misses easily (the default one does: docs/training.md). Depth shows it plainly: going
up an image column from the robot's feet, the floor's pixels end, and the next pixels see
something well below the floor (the lower steps), or nothing (beyond the sensor's range, on a
ray that points down). Where enough neighbouring columns end the floor that way along one image
line, that line is a brink candidate; the geometry stage then verifies it (a nosing with a
measured drop behind it) like any other region.

Pixels (u, v); points in the camera frame (OpenCV optical), metres; heights along gravity.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from stairloc.inference.common.dataclass_config import (
    NON_NEGATIVE,
    OPEN_FRACTION,
    POSITIVE,
    limits,
)
from stairloc.inference.geometry.camera import Intrinsics, normalized_rays, project
from stairloc.inference.geometry.depth import valid_depth_mask
from stairloc.inference.geometry.gravity import GroundFrame


@dataclass(frozen=True)
class BrinkProposalConfig:
    """Brinks from depth (pipeline ``brink``): proposals where the detector finds nothing, and
    the measure of a lone brink's edge."""

    _limits = POSITIVE   # numeric fields without limits of their own

    enabled: bool = True
    step_px: int = 4               # sample every step_px-th row and column
    floor_tolerance_m: float = 0.04
    max_distance_m: float = 6.0    # a brink further than this is not proposed
    #: fraction of the sampled columns that must end in a drop
    min_columns: float = field(default=0.08, metadata=limits(OPEN_FRACTION))
    line_tolerance_px: float = 12.0
    margin_px: int = 20            # added above and below the brink line, and at its ends
    max_hole: int = 2              # samples without depth a floor run may cross
    confirm_angle_deg: float = 10.0  # the estimated nosing must run along the proposed line
    #: A lone brink (no step model in a region) is measured along its whole floor edge in
    #: depth (:mod:`~stairloc.inference.geometry.brink_edge`) rather than from its image lines.
    edge_from_depth: bool = True
    edge_step_px: int = 2            # every edge_step_px-th column of the region
    edge_beyond_px: int = 8          # rows above a floor end, half of which must be a drop
    #: fraction of the region's columns that must end their floor on the edge (its brink
    #: spans most of a flight's region; the top of a riser seen past holes does not)
    edge_min_columns: float = field(default=0.3, metadata=limits(OPEN_FRACTION))
    #: share of the pixels just beyond the edge that must have depth (the drop is measured
    #: on what is seen: a hole is as often a dark riser as a drop)
    edge_min_seen: float = field(default=0.05, metadata=limits(OPEN_FRACTION))
    edge_line_tolerance_px: float = 3.0
    edge_refine_px: int = field(default=3, metadata=limits(NON_NEGATIVE))  # rows searched
    edge_max_gap_m: float = 1.0      # wider gaps along the edge split it (the widest part kept)
    #: An edge's ends are followed past the region's sides by up to this share of its width on
    #: each side (0: not past them): a detector's box or a proposal's region cuts the brink as
    #: often as the flight's own ends do.
    edge_past_region: float = field(default=1.0, metadata=limits(NON_NEGATIVE))


@dataclass(frozen=True)
class BrinkProposal:
    """A floor edge with a drop beyond it: the image line v = slope * u + offset (pixels) over
    columns [u0, u1], the region of interest around it, and the floor height (metres, up,
    relative to the camera)."""

    roi: tuple[int, int, int, int]
    slope: float
    offset: float
    u0: float
    u1: float
    columns: int
    floor_height_m: float

    def as_dict(self) -> dict:
        return {"source": "depth-brink", "box_xyxy": [float(v) for v in self.roi],
                "line_px": [self.u0, self.slope * self.u0 + self.offset,
                            self.u1, self.slope * self.u1 + self.offset],
                "columns": self.columns, "floor_height_m": self.floor_height_m}


def _floor_height(height: np.ndarray, lower_half: np.ndarray, tol: float) -> float | None:
    """The commonest height (metres, up, relative to the camera) among lower-half points."""
    h = height[lower_half & np.isfinite(height)]
    h = h[h < -0.15]                                  # below the camera
    if len(h) < 50:
        return None
    bins = np.arange(h.min(), h.max() + 2 * tol, tol)
    counts, edges = np.histogram(h, bins)
    k = int(np.argmax(counts))
    near = h[(h >= edges[k] - tol) & (h <= edges[k + 1] + tol)]
    return float(np.median(near))


def _best_line(u: np.ndarray, v: np.ndarray, tol: float) -> tuple[float, float, np.ndarray]:
    """The image line most candidate points (u, v) lie within ``tol`` pixels of, refitted by
    least squares: (slope, offset, inliers). Lines through pairs of candidates are tried (all
    pairs of up to 40 points, evenly spread beyond: deterministic)."""
    n = len(u)
    idx = np.arange(n) if n <= 40 else np.linspace(0, n - 1, 40).round().astype(int)
    i, j = np.triu_indices(len(idx), k=1)
    i, j = idx[i], idx[j]
    ok = u[j] - u[i] > 0
    i, j = i[ok], j[ok]
    if len(i) == 0:
        return 0.0, float(np.median(v)), np.abs(v - np.median(v)) <= tol
    slope = (v[j] - v[i]) / (u[j] - u[i])
    offset = v[i] - slope * u[i]
    inliers = (np.abs(v[None, :] - (slope[:, None] * u[None, :] + offset[:, None]))
               <= tol * np.hypot(1.0, slope)[:, None])
    best = int(np.argmax(inliers.sum(axis=1)))
    keep, a, b = inliers[best], slope[best], offset[best]
    for _ in range(2):
        if keep.sum() < 2:
            break
        a, b = np.polyfit(u[keep], v[keep], 1)
        keep = np.abs(v - (a * u + b)) <= tol * np.hypot(1.0, a)
    return float(a), float(b), keep


def _nearest_line(u: np.ndarray, v: np.ndarray, need: float, tol: float, max_lines: int = 4
                  ) -> tuple[float, float, np.ndarray] | None:
    """Of the lines the candidate points form (each found as the best line of the points the
    earlier ones left, with at least ``need`` points), the one lowest in the image (mean row
    of its points): for a camera looking ahead, the nearest floor edge. A stairwell's far edge
    and sides are drops too; the near edge is where the flight starts."""
    left = np.ones(len(u), dtype=bool)
    found = []
    for _ in range(max_lines):
        if left.sum() < need:
            break
        a, b, keep_left = _best_line(u[left], v[left], tol)
        keep = np.zeros(len(u), dtype=bool)
        keep[np.nonzero(left)[0][keep_left]] = True
        if keep.sum() < need:
            break
        found.append((float(v[keep].mean()), a, b, keep))
        left &= ~keep
    if not found:
        return None
    _, a, b, keep = max(found, key=lambda f: f[0])
    return a, b, keep


def _floor_ends(on_floor: np.ndarray, valid: np.ndarray, near: np.ndarray, drop: np.ndarray,
                max_hole: int, beyond: int = 2, need: int = 2) -> np.ndarray:
    """Per sampled column (rows top to bottom): the row where the floor run that starts at the
    robot's feet ends with a drop beyond it, or -1.

    The run starts at the bottom-most floor sample of the last two rows and goes up while the
    next valid sample is floor, crossing at most ``max_hole`` samples without depth; it must end
    below the top row, within range (``near``), with at least ``need`` of the ``beyond``
    samples above its end a ``drop`` (all of them where fewer are left). All columns walk
    together, one row at a time."""
    n_rows, n_cols = on_floor.shape
    starts = on_floor[-2:].any(axis=0)
    # Rows counted upwards from the bottom (i = n_rows - 1 - row), every column at once: the
    # walk stops at the first row above its start that is seen and not floor, or that ends a
    # run of more than max_hole rows without depth; it ends on the last floor row before that.
    up_valid, up_floor = valid[::-1], on_floor[::-1]
    i = np.arange(n_rows)[:, None]
    start_i = np.where(on_floor[-1], 0, 1)
    last_valid = np.maximum.accumulate(np.where(up_valid, i, -1), axis=0)
    stop = ((up_valid & ~up_floor) | (i - last_valid > max_hole)) & (i > start_i)
    first_stop = np.where(stop.any(axis=0), np.argmax(stop, axis=0), n_rows)
    last_floor = np.maximum.accumulate(np.where(up_floor, i, -1), axis=0)
    end_i = last_floor[np.maximum(first_stop - 1, 0), np.arange(n_cols)]
    end = np.where(starts, n_rows - 1 - end_i, 0)
    cols = np.arange(n_cols)
    ok = starts & (end > 0) & near[end, cols]
    above = end[None, :] - np.arange(1, beyond + 1)[:, None]          # (beyond, n_cols)
    inside = above >= 0
    n_drop = (drop[np.maximum(above, 0), cols[None, :]] & inside).sum(axis=0)
    enough = n_drop >= np.minimum(need, inside.sum(axis=0))
    # Floor again just beyond the end: holes in the floor (a dark patch, speckle), no drop.
    floor_again = (on_floor[np.maximum(above, 0), cols[None, :]] & inside).any(axis=0)
    return np.where(ok & enough & ~floor_again, end, -1)


@dataclass(frozen=True)
class _Heights:
    """Depth samples on a grid of rows and columns seen on the ground: their z (metres), which
    are in range, how far each ray points down (per unit of z), the height of what each sees
    (metres, up, relative to the camera; NaN without depth) and each ray's length per unit
    of z."""

    z: np.ndarray
    valid: np.ndarray
    down: np.ndarray
    height: np.ndarray
    ray_len: np.ndarray


def _grid_heights(depth: np.ndarray, rows: np.ndarray, cols: np.ndarray, intr: Intrinsics,
                  frame: GroundFrame, min_range_m: float, max_range_m: float) -> _Heights:
    """:class:`_Heights` of ``depth`` (z, metres) at the pixels rows x cols."""
    z = depth[np.ix_(rows, cols)].astype(np.float64)
    valid = valid_depth_mask(z, min_range_m, max_range_m)
    g = frame.gravity                    # a ray (x, y, 1) points down by g . (x, y, 1)
    if intr.distorted:
        uu, vv = np.meshgrid(cols.astype(np.float64), rows.astype(np.float64))
        xy = normalized_rays(np.column_stack((uu.ravel(), vv.ravel())), intr)
        x, y = xy[:, 0].reshape(z.shape), xy[:, 1].reshape(z.shape)
    else:                                # a pinhole's rays: one x per column, one y per row
        x = ((cols - intr.cx) / intr.fx)[None, :]
        y = ((rows - intr.cy) / intr.fy)[:, None]
    down = g[0] * x + g[1] * y + g[2]    # > 0: the ray points downwards
    height = -down * np.where(valid, z, np.nan)
    return _Heights(z, valid, down, height, np.sqrt(x * x + y * y + 1.0))


def _floor_of(g: _Heights, rows: np.ndarray, frame: GroundFrame, lower_from: float,
              tol: float) -> float | None:
    """The floor's height (metres, up, relative to the camera) under ``g``: from the camera
    height where known, else the commonest low height of the rows from ``lower_from`` down."""
    if frame.camera_height_m is not None:
        return -frame.camera_height_m
    lower = np.broadcast_to((rows >= lower_from)[:, None], g.height.shape)
    return _floor_height(g.height, lower, tol)


def _edge_rows(g: _Heights, floor: float, cfg: BrinkProposalConfig, drop_min_m: float,
               beyond: int = 2, need: int = 2) -> np.ndarray:
    """Per column of ``g``, the row where the floor (height ``floor``, metres, up) that starts
    at the bottom ends in a drop (at least ``drop_min_m`` lower, or a downward ray that sees
    nothing), within ``cfg.max_distance_m``; -1 where it does not (see :func:`_floor_ends`)."""
    on_floor = np.abs(g.height - floor) <= cfg.floor_tolerance_m
    below = g.height < floor - drop_min_m
    unseen_down = ~g.valid & (g.down > 0.02)
    near = np.where(g.valid, g.z * g.ray_len, np.inf) <= cfg.max_distance_m
    return _floor_ends(on_floor, g.valid, near, below | unseen_down, cfg.max_hole, beyond, need)


def propose_brink_roi(depth: np.ndarray, intr: Intrinsics, frame: GroundFrame,
                      cfg: BrinkProposalConfig = BrinkProposalConfig(),
                      min_range_m: float = 0.1, max_range_m: float = 10.0,
                      drop_min_m: float = 0.10) -> BrinkProposal | None:
    """The nearest floor edge with a drop beyond it along which enough image columns end their
    floor (``cfg.min_columns``), or None. A drop: what lies beyond is at least ``drop_min_m``
    below the floor (the geometry's ``brink_drop_min_m``, the one threshold of a brink), or
    a downward ray sees nothing.

    ``depth``: (H, W) z-depth in metres aligned with the image; holes 0 or NaN. ``frame``:
    gravity (and the camera height, which fixes the floor; without it the commonest height
    of the lower half of the image is taken for the floor).
    """
    h_img, w_img = depth.shape
    s = max(1, int(cfg.step_px))
    rows, cols = np.arange(s // 2, h_img, s), np.arange(s // 2, w_img, s)
    g = _grid_heights(depth, rows, cols, intr, frame, min_range_m, max_range_m)
    floor = _floor_of(g, rows, frame, h_img / 2, cfg.floor_tolerance_m)
    if floor is None:
        return None
    brink_rows = _edge_rows(g, floor, cfg, drop_min_m)
    found = np.nonzero(brink_rows >= 0)[0]
    if len(found) < max(3, cfg.min_columns * len(cols)):
        return None
    u = cols[found].astype(np.float64)
    v = rows[brink_rows[found]].astype(np.float64)
    need = max(3, cfg.min_columns * len(cols))
    line = _nearest_line(u, v, need, cfg.line_tolerance_px)
    if line is None:
        return None
    a, b, keep = line
    u, v = u[keep], v[keep]
    m = cfg.margin_px
    roi = (int(max(0, u.min() - m)), int(max(0, v.min() - m)),
           int(min(w_img, u.max() + m + 1)), int(min(h_img, v.max() + m + 1)))
    return BrinkProposal(roi, a, b, float(u.min()), float(u.max()), int(keep.sum()),
                         float(floor))


def confirms(proposal: BrinkProposal, first_step_cam: np.ndarray, nosing_dir_cam: np.ndarray,
             intr: Intrinsics, cfg: BrinkProposalConfig) -> bool:
    """Whether an estimate found in a proposal's region is that brink: its first step
    (camera frame, metres) projects onto the proposed line, within its columns, and its
    nosing direction (unit, camera frame) runs along the line in the image. Lines that
    cross the region (a flight's side, a wall) give estimates that fail this."""
    p = np.asarray(first_step_cam, dtype=np.float64).reshape(3)
    d = np.asarray(nosing_dir_cam, dtype=np.float64).reshape(3)
    px = project(np.stack([p, p + 0.2 * d]), intr)
    if not np.all(np.isfinite(px)):
        return False
    (u, v), along = px[0], px[1] - px[0]
    tol = 2 * cfg.line_tolerance_px
    on_line = abs(v - (proposal.slope * u + proposal.offset)) <= tol * np.hypot(1, proposal.slope)
    within = proposal.u0 - tol <= u <= proposal.u1 + tol
    line_dir = np.array([1.0, proposal.slope]) / np.hypot(1.0, proposal.slope)
    cos = abs(float(along @ line_dir)) / max(float(np.linalg.norm(along)), 1e-12)
    return bool(on_line and within and cos >= np.cos(np.radians(cfg.confirm_angle_deg)))
