"""One frame's result as a coloured 3D point cloud, for a viewer (``stairloc localize --vis-3d``).

The region's depth pixels coloured by the image, the estimate's nosings (the step model's: the
first nosing and those ``run_m`` further up or down the flight, ``width_m`` wide) in green, and
the stair frame at the first step: x along the nosings red, y (gravity, down) green, z up the
run blue, 0.3 m each. Every point is in the camera frame (OpenCV optical: x right, y down,
z forward), metres; lines are drawn as points 5 mm apart.
"""

from __future__ import annotations

import math

import numpy as np

from stairloc.inference.geometry.camera import Intrinsics, unproject
from stairloc.inference.geometry.depth import valid_depth_mask

NOSING_RGB = (0, 230, 0)
AXIS_RGB = ((255, 0, 0), (0, 255, 0), (0, 0, 255))
_SPACING_M = 0.005


def _line(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Points (camera frame, metres) from ``a`` to ``b``, 5 mm apart."""
    n = max(2, int(math.ceil(float(np.linalg.norm(b - a)) / _SPACING_M)) + 1)
    return a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)


def estimate_points(estimate) -> tuple[np.ndarray, np.ndarray]:
    """(points (N, 3), colours (N, 3) uint8 RGB) of a stair estimate's nosings and frame; camera
    frame, metres."""
    R = np.asarray(estimate.rotation, dtype=np.float64)
    first = np.asarray(estimate.first_step_m, dtype=np.float64)
    along = R[:, 0] * (estimate.width_m or 1.0) / 2
    run_axis, up = R[:, 2], -R[:, 1]
    sign = {"up": 1.0, "down": -1.0}.get(estimate.direction)
    steps = estimate.n_steps if estimate.run_m and estimate.rise_m and sign else 1
    parts, colours = [], []
    for k in range(steps):
        mid = first + k * ((estimate.run_m or 0.0) * run_axis
                           + (sign or 0.0) * (estimate.rise_m or 0.0) * up)
        pts = _line(mid - along, mid + along)
        parts.append(pts)
        colours.append(np.tile(NOSING_RGB, (len(pts), 1)))
    for axis, rgb in zip(R.T, AXIS_RGB, strict=True):
        pts = _line(first, first + 0.3 * axis)
        parts.append(pts)
        colours.append(np.tile(rgb, (len(pts), 1)))
    return np.concatenate(parts), np.concatenate(colours).astype(np.uint8)


def region_points(depth: np.ndarray, intr: Intrinsics, roi: tuple[int, int, int, int] | None,
                  max_points: int) -> tuple[np.ndarray, np.ndarray]:
    """(points (N, 3) camera frame, metres; their pixels (N, 2) (u, v)) of the valid depth
    (metres) in ``roi`` (the whole image when None), every stride-th pixel so that at most
    about ``max_points`` come back."""
    h, w = depth.shape
    x0, y0, x1, y1 = roi if roi is not None else (0, 0, w, h)
    stride = max(1, int(math.ceil(math.sqrt((x1 - x0) * (y1 - y0) / max_points))))
    vv, uu = np.mgrid[y0:y1:stride, x0:x1:stride]
    z = depth[vv, uu].astype(np.float64)
    ok = valid_depth_mask(z, 0.1, 20.0)
    pixels = np.column_stack((uu[ok], vv[ok]))
    return unproject(pixels, z[ok], intr), pixels


def scene_cloud(rgb: np.ndarray, depth: np.ndarray, intr: Intrinsics, result,
                max_points: int = 300_000) -> tuple[np.ndarray, np.ndarray]:
    """(points (N, 3), colours (N, 3) uint8 RGB): the depth pixels of ``result``'s region (the
    whole image without one; at most ``max_points``, evenly strided) coloured by ``rgb``, and
    the estimate's nosings and frame where there is one. Camera frame, metres."""
    pts, pixels = region_points(depth, intr, result.roi, max_points)
    points = [pts]
    colours = [rgb[pixels[:, 1], pixels[:, 0]].astype(np.uint8)]
    if result.estimate is not None:
        p, c = estimate_points(result.estimate)
        points.append(p)
        colours.append(c)
    return np.concatenate(points), np.concatenate(colours)
