"""Does the depth image show an edge along a 3D line? Used to grow and complete nosings.

Points in the camera frame (OpenCV optical), metres; pixels (u, v).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from stairloc.inference.geometry.camera import Intrinsics, project, unproject
from stairloc.inference.geometry.depth import DepthSamplingConfig, _nanmedian, valid_depth_mask


def edge_support(points: np.ndarray, direction: np.ndarray, depth: np.ndarray,
                 intr: Intrinsics, tolerance_m: np.ndarray | float,
                 depth_cfg: DepthSamplingConfig) -> np.ndarray:
    """For points (N, 3) on a 3D line of unit ``direction`` ((3,), or (N, 3): one line per
    point, so that several lines are judged in one call): does the depth image show an edge
    through each one? (:func:`edge_profile`'s ``supported``.)"""
    return edge_profile(points, direction, depth, intr, tolerance_m, depth_cfg).supported


class EdgeProfile(NamedTuple):
    """What the depth image shows at points on 3D lines (each (N,))."""

    #: An edge passes through the point.
    supported: np.ndarray
    #: The depth step across the line (metres; NaN where a side has no depth): the median
    #: depth a few pixels out on the image normal's positive side minus that on its negative
    #: side.
    step: np.ndarray
    #: Something stands in front of the point: every pixel with depth across the line there
    #: (at least ``depth_cfg.min_side_valid`` of them) is nearer than the point by more than
    #: the tolerance. The line may go on behind it.
    occluded: np.ndarray


def edge_profile(points: np.ndarray, direction: np.ndarray, depth: np.ndarray,
                 intr: Intrinsics, tolerance_m: np.ndarray | float,
                 depth_cfg: DepthSamplingConfig) -> EdgeProfile:
    """For points (N, 3) on 3D lines of unit ``direction`` ((3,) or (N, 3)), camera frame,
    metres: whether the depth image shows an edge through each one, the depth step across it
    and whether something hides it (:class:`EdgeProfile`). Along one nosing the step keeps its
    sign and size (a riser on one side, a tread on the other); where the line runs on past the
    flight's end across a wall or a box, it does not.

    Yes when (a) a pixel within ``depth_cfg.window_px`` of the point's projection, across the
    line, has a depth within ``tolerance_m`` of the point's z (a surface passes through the
    line), and (b) the surfaces a few pixels out on the two sides do not continue one plane
    through the point (they are not collinear with it in 3D, or the farther one lies more than
    ``tolerance_m`` off the line through the point and the nearer one): beyond a brink's end
    the floor goes on flat, and that is no edge.
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    h, w = depth.shape
    n = len(pts)
    if n == 0:
        return EdgeProfile(np.zeros(0, dtype=bool), np.zeros(0), np.zeros(0, dtype=bool))
    in_front = pts[:, 2] > depth_cfg.min_range_m
    ref = pts[np.argmax(in_front)] if in_front.any() else np.array([0.0, 0.0, 1.0])
    safe = np.where(in_front[:, None], pts, ref)
    px = project(safe, intr)
    dirs = np.broadcast_to(np.asarray(direction, dtype=np.float64), (n, 3))
    ends = project(np.stack([safe, safe + 0.01 * dirs], axis=1).reshape(-1, 3),
                   intr).reshape(n, 2, 2)
    along = ends[:, 1] - ends[:, 0]
    normal = np.column_stack((-along[:, 1], along[:, 0]))
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)

    def sample(q: np.ndarray) -> np.ndarray:
        col, row = np.rint(q[..., 0]).astype(np.int64), np.rint(q[..., 1]).astype(np.int64)
        inside = (col >= 0) & (col < w) & (row >= 0) & (row < h)
        vals = depth[row.clip(0, h - 1), col.clip(0, w - 1)].astype(np.float64)
        ok = inside & valid_depth_mask(vals, depth_cfg.min_range_m, depth_cfg.max_range_m)
        return np.where(ok, vals, np.nan)

    win = np.arange(-depth_cfg.window_px, depth_cfg.window_px + 1, dtype=np.float64)
    vals = sample(px[:, None, :] + win[None, :, None] * normal[:, None, :])
    tol = np.broadcast_to(np.asarray(tolerance_m, dtype=np.float64), (n,))
    with np.errstate(invalid="ignore"):
        through = (np.abs(vals - pts[:, 2, None]) <= tol[:, None]).any(axis=1)
        seen = np.isfinite(vals)
        occluded = ((seen.sum(axis=1) >= depth_cfg.min_side_valid)
                    & ~(seen & (vals >= pts[:, 2, None] - tol[:, None])).any(axis=1))

    side_offsets = np.arange(depth_cfg.min_offset_px + 1,
                             depth_cfg.min_offset_px + depth_cfg.window_px, dtype=np.float64)
    mid = float(side_offsets.mean())
    reps, sides, missing = [], [], np.zeros(n, dtype=bool)
    for sgn in (1.0, -1.0):
        q = px[:, None, :] + sgn * side_offsets[None, :, None] * normal[:, None, :]
        d = _nanmedian(sample(q), axis=1)
        reps.append(unproject(px + sgn * mid * normal, np.nan_to_num(d), intr))
        sides.append(d)
        missing |= ~np.isfinite(d)
    va, vb = reps[0] - pts, reps[1] - pts
    na, nb = np.linalg.norm(va, axis=1), np.linalg.norm(vb, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        cos = np.sum(va * vb, axis=1) / (na * nb)
        # Seen at a grazing angle, a drop's far side lies nearly on the ray through the near
        # side, but far from the point: its distance off the near side's line tells it from
        # a floor going on flat.
        near = np.where((na <= nb)[:, None], va, vb)
        far = np.where((na <= nb)[:, None], vb, va)
        shortest = np.minimum(na, nb)
        off = np.where(shortest > 1e-6,
                       np.linalg.norm(np.cross(far, near), axis=1) / np.maximum(shortest, 1e-6),
                       0.0)
    edge = ~missing & ((cos > -0.97) | (off > tol))
    return EdgeProfile(through & edge & in_front, np.where(in_front, sides[0] - sides[1], np.nan),
                       occluded & in_front)
