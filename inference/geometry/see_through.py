"""Whether the surface between a flight's nosings is a staircase's: nothing seen beyond them.

Between two consecutive nosings of a staircase the camera sees the lower step's tread and the
upper step's riser (ascending), or the lower tread (descending): every point there lies at or in
front of the farther nosing along the run. Edges that are only spaced like steps show what lies
behind them between the lines: a shelf's boards its back wall, a bench and the shelf behind it
the space under the seat, a railing's bars the corridor. :func:`see_through_share` measures that
share of the depth between the nosings.

Frames: points in the camera frame (OpenCV optical: x right, y down, z forward), metres; run
distances on the gravity-aligned ground frame (:class:`~stairloc.inference.geometry.gravity.
GroundFrame`).
"""

from __future__ import annotations

import itertools
from typing import TYPE_CHECKING

import numpy as np

from stairloc.inference.geometry.camera import Intrinsics, project, unproject
from stairloc.inference.geometry.depth import DepthSamplingConfig, valid_depth_mask
from stairloc.inference.geometry.gravity import GroundFrame

if TYPE_CHECKING:
    from stairloc.inference.geometry.stair import Nosing

#: Where along each nosing pair the depth is read: this many places across their common extent
#: (its outer tenth left out on each side) ...
COLUMNS = 16
#: ... and this many between the two lines, away from the smeared depth at each edge.
BETWEEN = np.linspace(0.2, 0.8, 7)


def _point_at(nosing: Nosing, t: np.ndarray, frame: GroundFrame, nosing_dir_g: np.ndarray
              ) -> np.ndarray:
    """Points (n, 3) of ``nosing``'s 3D line (camera frame) at ground coordinates ``t`` along
    the nosing direction."""
    line = nosing.line
    along = float(frame.to_ground(line.direction[None])[0] @ nosing_dir_g)
    here = float(frame.to_ground(line.centroid[None])[0] @ nosing_dir_g)
    return line.centroid + np.outer((t - here) / along, line.direction)


def nosing_span(nosing: Nosing, frame: GroundFrame, nosing_dir_g: np.ndarray
                ) -> tuple[float, float]:
    """Where ``nosing``'s 3D line starts and ends along the ground direction ``nosing_dir_g``
    (ground-frame metres)."""
    line = nosing.line
    ends = line.centroid + np.outer(line.extent, line.direction)
    t = frame.to_ground(ends) @ nosing_dir_g
    return float(t.min()), float(t.max())


#: A pair of nosings is one step of the flight when its run and rise are the flight's within
#: this fraction.
STEP_TOLERANCE = 0.25
#: How far (metres) above or below the riser opening a ray may cross it and still count as
#: passing through it (the nosings' height error, a tread slab's rounded edge).
GAP_MARGIN_M = 0.03


def _one_step_up(near_n: Nosing, far_n: Nosing, run_m: float, rise_m: float) -> bool:
    """Are ``near_n`` and ``far_n`` one ascending step of a flight of ``run_m`` and (signed,
    positive up) ``rise_m``, metres? (Pairs a missed nosing apart are not: allowing openings
    there too let 6 of 240 corridor frames' shelves through.)"""
    ds, dh = far_n.s - near_n.s, far_n.h - near_n.h
    return (rise_m > 0 and abs(ds - run_m) <= STEP_TOLERANCE * run_m
            and abs(dh - rise_m) <= STEP_TOLERANCE * rise_m)


def _through_riser_gap(g: np.ndarray, s: np.ndarray, near_n: Nosing, far_n: Nosing
                       ) -> np.ndarray:
    """For ground-frame points ``g`` (n, 3) at run distances ``s`` beyond ``far_n``, one
    ascending step above ``near_n``: does the ray from the camera to each cross the farther
    nosing's riser plane (run ``far_n.s``) between the two nosings' heights, the only opening
    an open-riser step has?

    The crossing height depends on the pixel's ray only, not on its (noisy) depth.
    """
    crossing = far_n.s / np.maximum(s, 1e-9) * -g[:, 1]     # height relative to the camera, up
    return (crossing >= near_n.h - GAP_MARGIN_M) & (crossing <= far_n.h + GAP_MARGIN_M)


def see_through_share(chain: list[Nosing], depth: np.ndarray, intr: Intrinsics,
                      frame: GroundFrame, nosing_dir_g: np.ndarray, run_axis_g: np.ndarray,
                      tolerance_m: float, depth_cfg: DepthSamplingConfig = DepthSamplingConfig(),
                      open_step: tuple[float, float] | None = None) -> tuple[float, int]:
    """Share of the depth samples between consecutive nosings of ``chain`` (nearest first)
    that lie farther along the run than the farther nosing of their pair by more than
    ``tolerance_m`` plus three times the depth noise; and how many samples had depth.

    ``depth``: (H, W) z-depth in metres; ``nosing_dir_g``, ``run_axis_g``: unit ground-frame
    directions of the nosings and of the run (away from the camera). Pairs whose lines are
    less than 3 px apart in the image, or that do not overlap along the nosings, give no
    samples; holes in the depth are skipped.
    """
    h, w = depth.shape[:2]
    beyond = seen = 0
    for a, b in itertools.pairwise(chain):
        if abs(float(frame.to_ground(a.line.direction[None])[0] @ nosing_dir_g)) < 0.5 or \
                abs(float(frame.to_ground(b.line.direction[None])[0] @ nosing_dir_g)) < 0.5:
            continue
        (a0, a1), (b0, b1) = (nosing_span(n, frame, nosing_dir_g) for n in (a, b))
        t0, t1 = max(a0, b0), min(a1, b1)
        if t1 <= t0:
            continue
        margin = 0.1 * (t1 - t0)
        t = np.linspace(t0 + margin, t1 - margin, COLUMNS)
        pa = project(_point_at(a, t, frame, nosing_dir_g), intr)
        pb = project(_point_at(b, t, frame, nosing_dir_g), intr)
        ok = np.isfinite(pa).all(1) & np.isfinite(pb).all(1) & \
            (np.linalg.norm(pb - pa, axis=1) >= 3.0)
        if not ok.any():
            continue
        px = pa[ok, None, :] + BETWEEN[None, :, None] * (pb[ok] - pa[ok])[:, None, :]
        px = px.reshape(-1, 2)
        col, row = np.rint(px[:, 0]).astype(int), np.rint(px[:, 1]).astype(int)
        inside = (col >= 0) & (col < w) & (row >= 0) & (row < h)
        col, row = col[inside], row[inside]
        z = depth[row, col].astype(np.float64)
        valid = valid_depth_mask(z, depth_cfg.min_range_m, depth_cfg.max_range_m)
        if not valid.any():
            continue
        z = z[valid]
        pts = unproject(np.column_stack((col[valid], row[valid])).astype(np.float64), z, intr)
        g = frame.to_ground(pts)
        s = g @ run_axis_g
        near_n, far_n = (a, b) if a.s <= b.s else (b, a)
        out = s > far_n.s + tolerance_m + 3.0 * depth_cfg.sigma(z)
        if open_step is not None and _one_step_up(near_n, far_n, *open_step):
            out &= ~_through_riser_gap(g, s, near_n, far_n)
        beyond += int(np.count_nonzero(out))
        seen += int(len(z))
    return (beyond / seen if seen else 0.0), seen
