"""Depth of one camera seen from another: a depth image registered to the colour image, as a
RealSense SDK's ``align`` to colour does, for recordings that keep the two streams apart (a
RealSense viewer ``.bag``) and for the active-stereo renderer's left-IR depth.

Frames: each camera's own optical frame (OpenCV: x right, y down, z forward), metres.
``colour_T_depth`` (4 x 4) maps a point of the depth camera's frame into the colour camera's.
"""

from __future__ import annotations

import math

import numpy as np

from stairloc.inference.geometry.camera import Intrinsics, normalized_rays, project

#: The most colour pixels (across and down) one depth pixel fills.
MAX_SPAN_PX = 16


def register_depth(depth: np.ndarray, depth_intr: Intrinsics, colour_intr: Intrinsics,
                   colour_T_depth: np.ndarray) -> np.ndarray:
    """The colour camera's depth (z in its frame, metres; (H, W) of ``colour_intr``, float32,
    0 = none) from the depth camera's ``depth`` (z, metres, 0 or non-finite = none).

    The SDK's rule (librealsense's align to colour): each depth pixel's top-left corner, at its
    depth, is moved into the colour frame and projected, and goes to the colour pixel
    round(p + 0.5); where the depth image has fewer pixels per degree than the colour image
    (a D4xx's wide depth field), the bottom-right corner too, and every colour pixel from the
    first to the second gets the depth, so no cracks open between them (and near surfaces grow
    by a pixel to the right and down: the SDK's edge fattening). Where several land on one
    colour pixel the nearest wins, so an edge one camera sees past leaves a hole (occlusion).
    Unlike the SDK, which writes the depth camera's own z, the depth written is the colour
    camera's (they differ by the extrinsics' tilt and z offset: millimetres on a D4xx). Lens
    distortion is removed on the depth side and applied on the colour side where the
    intrinsics have it."""
    depth = np.asarray(depth)
    if depth.shape != (depth_intr.height, depth_intr.width):
        raise ValueError(f"depth is {depth.shape[1]}x{depth.shape[0]}, its intrinsics "
                         f"{depth_intr.width}x{depth_intr.height}")
    T = np.asarray(colour_T_depth, dtype=np.float64)
    c = colour_intr
    w, h = c.width, c.height
    v, u = np.nonzero(np.isfinite(depth) & (depth > 0))
    z = depth[v, u].astype(np.float64)
    coarser = any(pd < pc for pd, pc in zip(_pixels_per_degree(depth_intr),
                                            _pixels_per_degree(c), strict=True))
    # The top-left corner's point, in the colour frame; the bottom-right one is a pixel's
    # step (z / f along the depth camera's x and y) from it, where the depth camera has no
    # distortion.
    p0 = _transform(T, _unproject(u - 0.5, v - 0.5, z, depth_intr))
    if not coarser:
        p1 = p0
    elif depth_intr.distorted:
        p1 = _transform(T, _unproject(u + 0.5, v + 0.5, z, depth_intr))
    else:
        step = T[:3, 0] / depth_intr.fx + T[:3, 1] / depth_intr.fy
        p1 = tuple(p0[k] + z * step[k] for k in range(3))
    z_c = 0.5 * (p0[2] + p1[2])                    # the pixel's depth, colour frame
    ok = (p0[2] > 1e-6) & (p1[2] > 1e-6)
    u0, v0 = _pixel_index(p0, c, ok)
    u1, v1 = (u0, v0) if p1 is p0 else _pixel_index(p1, c, ok)
    z_c = z_c[ok]
    lo_u, hi_u = np.maximum(np.minimum(u0, u1), 0), np.minimum(np.maximum(u0, u1), w - 1)
    lo_v, hi_v = np.maximum(np.minimum(v0, v1), 0), np.minimum(np.maximum(v0, v1), h - 1)
    keep = (lo_u <= hi_u) & (lo_v <= hi_v)
    lo_u, hi_u, lo_v, hi_v, z_c = lo_u[keep], hi_u[keep], lo_v[keep], hi_v[keep], z_c[keep]
    out = np.full(h * w, np.inf)
    base = lo_v * w + lo_u
    # A rectangle wider than a few colour pixels is a point almost on the colour camera (far
    # nearer it than the depth camera): bounded, so that one such point costs no more.
    span_u = np.minimum(hi_u - lo_u, MAX_SPAN_PX)
    span_v = np.minimum(hi_v - lo_v, MAX_SPAN_PX)
    for du in range(int(span_u.max(initial=-1)) + 1):
        sel_u = np.flatnonzero(span_u >= du)
        for dv in range(int(span_v[sel_u].max(initial=-1)) + 1):
            sel = sel_u[span_v[sel_u] >= dv] if dv else sel_u
            np.minimum.at(out, base[sel] + (dv * w + du), z_c[sel])
    return np.where(np.isfinite(out), out, 0.0).reshape(h, w).astype(np.float32)


def _pixel_index(p: tuple[np.ndarray, ...], intr: Intrinsics, ok: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
    """The colour pixel (column, row) the SDK assigns a projected corner, round(p + 0.5), of
    the points where ``ok``."""
    uv = _project(tuple(q[ok] for q in p), intr)
    return np.rint(uv[0] + 0.5).astype(np.int64), np.rint(uv[1] + 0.5).astype(np.int64)


def _pixels_per_degree(intr: Intrinsics) -> tuple[float, float]:
    """Pixels per degree of field, across and down (the SDK's ``rs2_fov``)."""
    fov_x = math.atan2(intr.cx + 0.5, intr.fx) + math.atan2(intr.width - intr.cx - 0.5, intr.fx)
    fov_y = math.atan2(intr.cy + 0.5, intr.fy) + math.atan2(intr.height - intr.cy - 0.5,
                                                            intr.fy)
    return intr.width / math.degrees(fov_x), intr.height / math.degrees(fov_y)


def _unproject(u: np.ndarray, v: np.ndarray, z: np.ndarray, intr: Intrinsics
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pixel coordinates at z-depths -> the points' x, y, z in the camera frame, metres."""
    if intr.distorted:
        xy = normalized_rays(np.column_stack((u, v)).astype(np.float64), intr)
        return xy[:, 0] * z, xy[:, 1] * z, z
    return (u - intr.cx) / intr.fx * z, (v - intr.cy) / intr.fy * z, z


def _transform(T: np.ndarray, p: tuple[np.ndarray, ...]) -> tuple[np.ndarray, ...]:
    """Points (x, y, z arrays) moved by the 4 x 4 ``T``."""
    x, y, z = p
    return tuple(T[k, 0] * x + T[k, 1] * y + T[k, 2] * z + T[k, 3] for k in range(3))


def _project(p: tuple[np.ndarray, ...], intr: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """Points (x, y, z > 0 arrays) in the camera frame -> pixel columns and rows."""
    x, y, z = p
    if intr.distorted:
        uv = project(np.column_stack((x, y, z)), intr)
        return uv[:, 0], uv[:, 1]
    return intr.fx * x / z + intr.cx, intr.fy * y / z + intr.cy
