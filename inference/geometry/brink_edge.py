"""A descending flight's brink measured from depth over the whole width of a region.

From robot height a descending flight shows little more than its brink, and the image lines on
it are often short (a railing post, a box or a person in front cuts them; far away they are a
pixel high), so a brink taken from one line gets its yaw and its middle from a piece of the edge.
Depth shows the whole edge: in every image column of the region, the floor that starts at the
bottom of the region ends where the next pixels see something well below the floor (or nothing,
on a downward ray). Those ends, column by column, lie on one image line; its rays meet the floor
plane in the brink's 3D line, whose direction on the ground is the yaw and whose extent (over
gaps where something stands in front) is the flight's width.

Pixels (u, v); points in the camera frame (OpenCV optical), metres; heights along gravity, up,
relative to the camera; angles in radians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from stairloc.inference.geometry.brink import (
    BrinkProposalConfig,
    _edge_rows,
    _floor_of,
    _grid_heights,
    _Heights,
    _nearest_line,
)
from stairloc.inference.geometry.camera import Intrinsics, normalized_rays, project
from stairloc.inference.geometry.fitting import LineFit, fit_line, wrap_axial
from stairloc.inference.geometry.gravity import GroundFrame


@dataclass(frozen=True)
class BrinkEdge:
    """A floor edge with a drop beyond it, measured in depth.

    ``points``: where the image columns' floor ends meet the floor plane (N, 3), camera frame,
    metres; ``line``: their 3D line (camera frame); ``yaw``: the axial angle of the edge on the
    ground (radians, from x_G towards z_G, as the stair yaw) and ``yaw_se`` its 1-sigma error;
    ``drop_m``: the median depth below the floor of what is seen just beyond it, ``seen`` the
    share of the pixels there with depth; ``columns``: the columns that end on it.
    """

    points: np.ndarray
    line: LineFit
    yaw: float
    yaw_se: float
    drop_m: float
    seen: float
    columns: int


def _floor_plane_points(u: np.ndarray, v: np.ndarray, intr: Intrinsics, frame: GroundFrame,
                        floor: float) -> np.ndarray:
    """Where the rays of pixels (u, v) meet the floor (height ``floor``, metres, up, below the
    camera): (N, 3) camera frame, metres; rows of NaN for rays that do not point down."""
    rays = normalized_rays(np.column_stack((u, v)), intr)
    rays = np.column_stack((rays, np.ones(len(rays))))
    down = frame.to_ground(rays)[:, 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.where(down > 1e-6, -floor / down, np.nan)
    return rays * z[:, None]


def _hidden(a: np.ndarray, b: np.ndarray, depth: np.ndarray, intr: Intrinsics,
            step_m: float = 0.05, in_front_m: float = 0.1) -> bool:
    """Whether the stretch of 3D line from ``a`` to ``b`` (camera frame, metres) is hidden:
    at 80 % or more of its points every ``step_m``, the depth image sees something at least
    ``in_front_m`` nearer (a box, a post, a person standing on the floor before the edge)."""
    n = max(2, int(np.linalg.norm(b - a) / step_m))
    pts = a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)
    px = project(pts, intr)
    h, w = depth.shape
    col, row = np.rint(px[:, 0]).astype(np.int64), np.rint(px[:, 1]).astype(np.int64)
    inside = (col >= 0) & (col < w) & (row >= 0) & (row < h)
    z = depth[row.clip(0, h - 1), col.clip(0, w - 1)].astype(np.float64)
    with np.errstate(invalid="ignore"):
        nearer = inside & np.isfinite(z) & (z > 0) & (z < pts[:, 2] - in_front_m)
    return bool(nearer.mean() >= 0.8)


def _widest_run(points: np.ndarray, max_gap: float, depth: np.ndarray, intr: Intrinsics
                ) -> np.ndarray:
    """Indices of the points (N, 3) on an edge (camera frame, metres) in the longest stretch
    along it without a gap wider than ``max_gap`` metres that is not hidden (see
    :func:`_hidden`)."""
    line = fit_line(points)
    t = (points - line.centroid) @ line.direction
    order = np.argsort(t)
    ts = t[order]
    cuts = [k + 1 for k in np.flatnonzero(np.diff(ts) > max_gap)
            if not _hidden(line.centroid + ts[k] * line.direction,
                           line.centroid + ts[k + 1] * line.direction, depth, intr)]
    runs = np.split(order, cuts)
    return max(runs, key=lambda r: float(np.ptp(t[r])) if len(r) > 1 else 0.0)


def _drop_beyond(g, rows_end: np.ndarray, cols: np.ndarray, floor: float, beyond: int
                 ) -> tuple[float, float]:
    """The median depth (metres) below the floor of what the ``beyond`` samples above each
    column's floor end see, and the share of those samples that see anything. Only what is
    seen counts: a hole beyond an edge is as often a dark riser of an ascending flight as a
    drop."""
    above = rows_end[None, :] - np.arange(1, beyond + 1)[:, None]
    inside = above >= 0
    r, c = np.maximum(above, 0)[inside], np.broadcast_to(cols, above.shape)[inside]
    seen = g.valid[r, c]
    if not seen.any():
        return 0.0, 0.0
    return float(np.median(floor - g.height[r, c][seen])), float(seen.mean())


def measure_brink_edge(depth: np.ndarray, intr: Intrinsics, frame: GroundFrame,
                       roi: tuple[int, int, int, int], cfg: BrinkProposalConfig,
                       drop_min_m: float, min_range_m: float = 0.1, max_range_m: float = 10.0,
                       segments: np.ndarray | None = None, gray: np.ndarray | None = None,
                       span_px: int | None = None) -> BrinkEdge | None:
    """The nearest floor edge with a drop beyond it inside ``roi`` (x0, y0, x1, y1, pixels), or
    None: where fewer than ``cfg.edge_min_columns`` of the region's columns end their floor on
    one image line, or where the floor cannot be found.

    ``depth``: (H, W) z-depth in metres aligned with the image; holes 0 or NaN. ``frame``:
    gravity and, where known, the camera height (it fixes the floor; without it, the commonest
    height of the region's lower half is the floor). The region is looked at down to
    ``cfg.margin_px`` (at least half its height) below its bottom, so that the floor in front
    of an edge at its bottom is seen. ``segments``: the frame's image segments (N, 4)
    [u0, v0, u1, v1]; those on the edge's image line add their pixels to it. ``gray``: the
    (H, W) grey image, which places each column's edge to a fraction of a pixel. ``span_px``:
    the width (pixels) the edge is expected to span, where the region is wider than that (a
    band around a brink the lines gave, over the whole region's width so that its ends may
    reach past theirs): ``cfg.edge_min_columns`` is a fraction of it, not of the region.
    """
    h_img, w_img = depth.shape
    x0, y0, x1, y1 = (int(v) for v in roi)
    y1 = min(h_img, y1 + max(cfg.margin_px, (y1 - y0) // 2))
    beyond = max(1, int(cfg.edge_beyond_px))
    step = max(1, int(cfg.edge_step_px))
    # The rows beyond an edge at the region's top are looked at too: a column is judged on
    # all of its rows beyond the edge, never on the one or two the region's border leaves.
    rows = np.arange(max(0, y0 - beyond), y1)
    cols = np.arange(max(0, x0), min(w_img, x1), step)
    if len(rows) < 4 or len(cols) < 3:
        return None
    # The grid reaches past the region's sides (same columns inside it), for the walk along the
    # edge beyond its outermost columns; the edge itself is found inside the region.
    pad = int(cfg.edge_past_region * (x1 - x0))
    n_left = min(pad, int(cols[0])) // step
    wide = np.arange(int(cols[0]) - n_left * step, min(w_img, x1 + pad), step)
    g_wide = _grid_heights(depth, rows, wide, intr, frame, min_range_m, max_range_m)
    inner = slice(n_left, n_left + len(cols))
    g = _Heights(*(a[:, inner] for a in (g_wide.z, g_wide.valid, g_wide.down, g_wide.height,
                                         g_wide.ray_len)))
    floor = _floor_of(g, rows, frame, (max(0, y0) + rows[-1]) / 2, cfg.floor_tolerance_m)
    if floor is None:
        return None
    ends = _edge_rows(g, floor, cfg, drop_min_m, beyond, (beyond + 1) // 2)
    found = np.flatnonzero(ends >= 0)
    n_expected = len(cols) if span_px is None else min(len(cols), max(1, int(span_px) // step))
    need = max(5, cfg.edge_min_columns * n_expected)
    if len(found) < need:
        return None
    # The edge lies between a column's last floor row and the row above it; where the image
    # shows it, at the strongest change of brightness within a few rows of that.
    u, v = cols[found].astype(np.float64), rows[ends[found]] - 0.5
    if gray is not None:
        v = _refine_rows(gray, cols[found], v, cfg.edge_refine_px,
                         _holes_above(g.valid, ends[found], found, beyond))
    line = _nearest_line(u, v, need, cfg.edge_line_tolerance_px)
    if line is None:
        return None
    line = (line[0], line[1], _without_stray_rows(u, v, line[2], need))
    keep = found[line[2]]
    # Image segments on the edge's line add their pixels to its extent: seen at an angle, the
    # stairwell's side wall beyond the flight's outer end lies hardly below the floor, and no
    # column there shows a drop. The line itself (its yaw) is the columns' alone: segments a
    # pixel or two off it would tilt it by degrees at 5 m.
    seg_u, seg_v = _pixels_on_line(segments, line[0], line[1], cfg.edge_line_tolerance_px,
                                   step)
    # So do the columns next to the edge's ends with floor up to its line and something lower
    # than the floor beyond, if less than a drop: past a flight's outer end, seen at an
    # angle, the rays beyond the brink meet the stairwell's far side wall just below its top.
    ext_u = wide[_ends_extended(g_wide, floor, cfg, beyond, keep + n_left, line[0], line[1],
                                rows, wide)].astype(np.float64)
    seg_u, seg_v = np.concatenate((seg_u, ext_u)), np.concatenate((seg_v,
                                                                   line[0] * ext_u + line[1]))
    points = _floor_plane_points(np.concatenate((u[line[2]], seg_u)),
                                 np.concatenate((v[line[2]], seg_v)), intr, frame, floor)
    column = np.concatenate((keep, np.full(len(seg_u), -1)))
    ok = np.all(np.isfinite(points), axis=1)
    column, points = column[ok], points[ok]
    if (column >= 0).sum() < need:
        return None
    run = _widest_run(points, cfg.edge_max_gap_m, depth, intr)
    column, points = column[run], points[run]
    from_depth = column >= 0
    keep = column[from_depth]
    if len(keep) < need:
        return None
    drop, seen = _drop_beyond(g, ends[keep], keep, floor, beyond)
    if seen < cfg.edge_min_seen:
        return None
    flat = fit_line(frame.to_ground(points[from_depth])[:, [0, 2]])
    fit = fit_line(points[from_depth])
    t = (points - fit.centroid) @ fit.direction
    points = np.where(from_depth[:, None], points, fit.centroid + np.outer(t, fit.direction))
    edge_line = LineFit(fit.centroid, fit.direction, (float(t.min()), float(t.max())), fit.rms,
                        fit.n)
    yaw = wrap_axial(math.atan2(flat.direction[1], flat.direction[0]))
    return BrinkEdge(points, edge_line, yaw, flat.angle_standard_error(), drop, seen, len(keep))


def _ends_extended(g, floor: float, cfg: BrinkProposalConfig, beyond: int, keep: np.ndarray,
                   slope: float, offset: float, rows: np.ndarray, cols: np.ndarray,
                   max_skip: int = 2, min_lower: int = 2) -> np.ndarray:
    """The columns (indices into ``cols``) that continue an edge past its outermost columns
    ``keep``: in each, the two rows just below the edge's image line v = slope * u + offset
    are floor (height ``floor`` within ``cfg.floor_tolerance_m``, metres, up) where seen,
    and at least ``min_lower`` of the ``beyond`` rows above it see something lower than the
    floor, if less than a drop. The walk outwards from each end stops after more than
    ``max_skip`` columns in a row that do not."""
    tol = cfg.floor_tolerance_m
    line_row = np.floor(slope * cols + offset + 0.5).astype(np.int64) - rows[0]  # row below
    below = line_row[None, :] + np.arange(1, 3)[:, None]
    above = line_row[None, :] - np.arange(1, beyond + 1)[:, None]
    n = len(rows)
    c = np.arange(len(cols))[None, :]
    h_below = np.where((below >= 0) & (below < n), g.height[below.clip(0, n - 1), c], np.nan)
    h_above = np.where((above >= 0) & (above < n), g.height[above.clip(0, n - 1), c], np.nan)
    with np.errstate(invalid="ignore"):
        floor_below = (np.isfinite(h_below).any(axis=0)
                       & ~(np.abs(h_below - floor) > tol).any(axis=0))
        lower = (h_above < floor - tol).sum(axis=0) >= min_lower
    ends = _edge_rows(g, floor, cfg, tol, beyond, (beyond + 1) // 2)
    ends_on_line = (ends >= 0) & (np.abs(rows[np.maximum(ends, 0)] - 0.5 - (slope * cols + offset))
                                  <= cfg.edge_line_tolerance_px * math.hypot(1.0, slope))
    extends = ends_on_line | (floor_below & lower & (line_row >= 0) & (line_row < n))
    out: list[int] = []
    for start, step in ((int(keep.min()) - 1, -1), (int(keep.max()) + 1, 1)):
        k, skipped = start, 0
        while 0 <= k < len(cols) and skipped <= max_skip:
            if extends[k]:
                out.append(k)
                skipped = 0
            else:
                skipped += 1
            k += step
    return np.array(sorted(out), dtype=np.int64)


def _without_stray_rows(u: np.ndarray, v: np.ndarray, inliers: np.ndarray, need: float
                        ) -> np.ndarray:
    """``inliers`` (bool over the columns' edge pixels ``u``, ``v``) less the rows more than
    three robust sigmas (at least 0.75 px) off the least-squares line of the rest: a column
    whose refinement latched onto another change of brightness sits 1-2 px off an edge the
    others place to a tenth of one, and widens the yaw's error by half. No fewer than
    ``need`` are left."""
    kept = inliers
    for _ in range(3):        # the strays pull the first line towards them: fit again
        if kept.sum() < 3:
            break
        a, b = np.polyfit(u[kept], v[kept], 1)
        res = np.abs(v - (a * u + b))
        sigma = 1.4826 * float(np.median(res[kept]))
        again = inliers & (res <= max(3.0 * sigma, 0.75))
        if again.sum() < need or np.array_equal(again, kept):
            break
        kept = again
    return kept


def _holes_above(valid: np.ndarray, ends: np.ndarray, cols: np.ndarray, most: int
                 ) -> np.ndarray:
    """Per column ``cols`` of the grid ``valid`` (rows top to bottom), how many rows without
    depth lie directly above its floor end row ``ends`` (at most ``most``)."""
    k = np.arange(1, most + 1)
    rows = ends[:, None] - k[None, :]
    hole = ~valid[np.maximum(rows, 0), cols[:, None]] & (rows >= 0)
    return np.cumprod(hole, axis=1).sum(axis=1)


def _refine_rows(gray: np.ndarray, cols: np.ndarray, v: np.ndarray, radius: int,
                 holes: np.ndarray | None = None) -> np.ndarray:
    """Each column's edge row ``v`` (between two pixel rows) moved to the strongest vertical
    change of brightness within ``radius`` rows of it, to a fraction of a pixel (a parabola
    through the peak and its neighbours); kept where no change stands out.

    ``holes``: per column, the rows without depth just above ``v``; the edge may lie anywhere
    in them (a depth model or a sensor that drops the pixels at a discontinuity), so the search
    reaches that much farther up there."""
    h = gray.shape[0]
    holes = np.zeros(len(v), np.int64) if holes is None else np.asarray(holes, np.int64)
    base = np.rint(v + 0.5).astype(np.int64)                 # the row below the boundary
    k = np.arange(-radius - int(holes.max(initial=0)), radius + 1)
    lower = (base[:, None] + k[None, :]).clip(1, h - 1)      # boundaries between lower-1, lower
    diff = np.abs(gray[lower, cols[:, None]].astype(np.float64)
                  - gray[lower - 1, cols[:, None]].astype(np.float64))
    window = k[None, :] >= -radius - holes[:, None]
    diff = np.where(window, diff, np.nan)
    best = np.nanargmax(diff, axis=1)
    at = np.arange(len(v))
    peak = diff[at, best]
    left = diff[at, np.maximum(best - 1, 0)]
    right = diff[at, np.minimum(best + 1, len(k) - 1)]
    denom = left - 2 * peak + right
    with np.errstate(divide="ignore", invalid="ignore"):
        offset = np.where(denom < 0, 0.5 * (left - right) / denom, 0.0)
    first = np.argmax(window, axis=1)
    inner = (best > first) & (best < len(k) - 1)
    stands_out = peak >= 2.0 * np.nanmedian(diff, axis=1) + 4.0
    refined = lower[at, best] - 0.5 + np.clip(np.nan_to_num(offset), -0.5, 0.5)
    return np.where(inner & stands_out, refined, v)


def _pixels_on_line(segments: np.ndarray | None, slope: float, offset: float, tol: float,
                    step: float) -> tuple[np.ndarray, np.ndarray]:
    """Pixels (u, v), every ``step`` columns, of the segments (N, 4) [u0, v0, u1, v1] whose
    two ends lie within ``tol`` pixels of the image line v = slope * u + offset."""
    if segments is None or not len(segments):
        return np.zeros(0), np.zeros(0)
    seg = np.asarray(segments, dtype=np.float64).reshape(-1, 4)
    off = tol * math.hypot(1.0, slope)
    near = ((np.abs(seg[:, 1] - (slope * seg[:, 0] + offset)) <= off)
            & (np.abs(seg[:, 3] - (slope * seg[:, 2] + offset)) <= off)
            & (np.abs(seg[:, 2] - seg[:, 0]) >= step))
    us, vs = [], []
    for u0, v0, u1, v1 in seg[near]:
        u = np.arange(min(u0, u1), max(u0, u1), step)
        us.append(u)
        vs.append(v0 + (u - u0) * (v1 - v0) / (u1 - u0))
    if not us:
        return np.zeros(0), np.zeros(0)
    return np.concatenate(us), np.concatenate(vs)
