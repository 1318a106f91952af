"""The floor at an ascending flight's foot, from depth, where no camera height is given.

Why: an ascending flight's lowest nosings are often missed by the lines (seen against the
floor, behind something, or below the image's edge on a camera pitched up), and only a floor
tells how many: with a camera height the step model looks back down to it and counts the steps
hidden below the first nosing seen. A user who gives no ``--camera-height`` lost both, and the
first step came out a step or two up the flight (31 ascending flights seen level or pitched down
15 deg from 0.7 m, 1.5-4 m away: 8 more than 20 cm off, against 3 with the height given).

How (ground frame: gravity-aligned, origin at the camera; ``s`` along the run, ``h`` up;
metres): depth is sampled in the image below the first nosing, between its ends; the points
that lie in front of the flight (nearer along the run than the first nosing by a third of a
run) and lower than half a rise above it are binned by height; the lowest level that holds at
least ``min_share`` of them (and ``min_points``) is the floor, its height the median of the
points within one bin of it, if it reaches over 1.2 runs along the run. Treads of hidden steps
lie above the floor and are a run deep, so where depth does not reach the floor (the image
ends on a tread: a camera pitched up, close) none is reported and the flight is measured as
without a height. A floor level with the first nosing seen makes that nosing a floor edge (the
foot of the first riser, a crease), which the step model's floor edge rule then leaves out, as
with a height.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stairloc.inference.geometry.camera import Intrinsics, project, unproject
from stairloc.inference.geometry.depth import DepthSamplingConfig, valid_depth_mask
from stairloc.inference.geometry.gravity import GroundFrame

#: Samples this many grid rows apart (a grid row: ``step_px`` pixels or more) judge whether a
#: surface is level, and level means a slope of at most this (tan 15 deg).
_LEVEL_BASELINE_ROWS = 2
_LEVEL_SLOPE = 0.27
#: The floor's points reach over at least this many runs along the run (5th to 95th percentile).
_MIN_FLOOR_DEPTH_RUNS = 1.2
_MAX_SAMPLES = 3000


@dataclass(frozen=True)
class FloorEstimate:
    """The floor's height relative to the camera (metres, up: negative below it) and its
    1-sigma error."""

    height_m: float
    se_m: float


def floor_in_front(ends: np.ndarray, first_h: float, rise_m: float, run_m: float,
                   s_first: float, depth: np.ndarray, intr: Intrinsics, frame: GroundFrame,
                   nosing_dir_g: np.ndarray, run_axis_g: np.ndarray,
                   depth_cfg: DepthSamplingConfig, step_px: int = 2, min_points: int = 20,
                   min_share: float = 0.1) -> FloorEstimate | None:
    """The floor in front of an ascending flight whose first nosing seen runs between ``ends``
    ((2, 3), camera frame, metres: on its line where the flight's width begins and ends, which
    may reach past its own segments), at height ``first_h`` and run distance ``s_first``
    (ground frame, metres), with the flight's ``rise_m`` (> 0) and ``run_m``; None where depth
    shows no floor there.

    ``nosing_dir_g``, ``run_axis_g``: the flight's level nosing and run directions in the
    ground frame (the run away from the camera)."""
    h_img, w_img = depth.shape
    px = project(ends, intr)
    if not np.all(np.isfinite(px)):
        return None
    u0, u1 = sorted(float(v) for v in px[:, 0])
    # The middle 80 % of the nosing's columns: its ends meet side walls or stringers.
    pad = 0.1 * (u1 - u0)
    c0, c1 = max(0, int(np.ceil(u0 + pad))), min(w_img - 1, int(np.floor(u1 - pad)))
    r0 = int(np.ceil(max(px[:, 1]))) + 2
    if c1 <= c0 or r0 >= h_img:
        return None
    # At most about _MAX_SAMPLES samples: a level's height needs no more.
    step = max(step_px, int(np.ceil(np.sqrt((h_img - r0) * (c1 - c0 + 1) / _MAX_SAMPLES))))
    rows = np.arange(r0, h_img, step)
    cols = np.arange(c0, c1 + 1, step)
    z = depth[np.ix_(rows, cols)].astype(np.float64)
    valid = valid_depth_mask(z, depth_cfg.min_range_m, depth_cfg.max_range_m)
    if valid.sum() < min_points:
        return None
    vv, uu = np.meshgrid(rows.astype(np.float64), cols.astype(np.float64), indexing="ij")
    pts = np.full(z.shape + (3,), np.nan)
    pts[valid] = unproject(np.column_stack((uu[valid], vv[valid])), z[valid], intr)
    g = frame.to_ground(pts.reshape(-1, 3)).reshape(pts.shape)
    s, h, t = g @ run_axis_g, -g[..., 1], g @ nosing_dir_g
    t_first = frame.to_ground(ends) @ nosing_dir_g
    # Level surfaces only: down a column, the height changes little against the run distance
    # (a riser's heights span a whole rise at one distance and would blur the levels).
    level = np.zeros(z.shape, dtype=bool)
    gap = _LEVEL_BASELINE_ROWS
    if z.shape[0] > gap:
        dh, ds = h[gap:] - h[:-gap], s[gap:] - s[:-gap]
        with np.errstate(invalid="ignore"):
            flat = np.abs(dh) <= _LEVEL_SLOPE * np.abs(ds)
        level[:-gap] |= flat
        level[gap:] |= flat
    with np.errstate(invalid="ignore"):
        front = (valid & level & (t >= t_first.min()) & (t <= t_first.max())
                 & (s < s_first - run_m / 3.0) & (h < first_h + 0.5 * rise_m))
    hf = h[front]
    if len(hf) < min_points:
        return None
    # Bins a little wider than the depth noise at the points' distance (and 2 cm at least).
    sigma = float(depth_cfg.sigma(float(np.median(z[front]))))
    width = max(0.02, 2.0 * sigma)
    bins = np.arange(hf.min() - width, hf.max() + 2.0 * width, width)
    counts, edges = np.histogram(hf, bins)
    need = max(min_points, min_share * len(hf))
    sf = s[front]
    for k in np.flatnonzero(counts):
        around = counts[max(0, k - 1): k + 2].sum()
        if around >= need:
            inside = (hf >= edges[max(0, k - 1)]) & (hf <= edges[min(len(counts), k + 2)])
            near = hf[inside]
            # A floor reaches well in front of the flight; the tread of a hidden step is one
            # run deep: then the floor is out of view and none is reported.
            depth_along = float(np.percentile(sf[inside], 95) - np.percentile(sf[inside], 5))
            if depth_along < _MIN_FLOOR_DEPTH_RUNS * run_m:
                return None
            spread = float(np.std(near))
            return FloorEstimate(float(np.median(near)),
                                 max(spread / np.sqrt(len(near)), 0.005))
    return None
