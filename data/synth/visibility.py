"""Which parts of a 3D segment a camera sees, judged against the exact depth image.

Points in the camera frame (OpenCV optical: x right, y down, z forward), metres; pixels (u, v).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stairloc.inference.geometry.camera import Intrinsics


@dataclass(frozen=True)
class VisibleSegment:
    """The visible part of a 3D segment: samples, 2D end points of the visible run, fraction."""

    points: np.ndarray          # (n, 3) visible sample points, camera frame
    pixels: np.ndarray          # (n, 2) their pixels
    image_segment: np.ndarray   # [u0, v0, u1, v1] from the first to the last visible sample
    fraction: float             # visible share of the whole segment's samples


def _pinhole(points: np.ndarray, intr: Intrinsics) -> np.ndarray:
    """The scene model's own projection (distortion-free), independent of the pipeline's."""
    z = points[:, 2]
    return np.column_stack((intr.fx * points[:, 0] / z + intr.cx,
                            intr.fy * points[:, 1] / z + intr.cy))


def visible_part(a: np.ndarray, b: np.ndarray, depth: np.ndarray, intr: Intrinsics,
                 tolerance_m: float = 0.02, radius_px: int = 1) -> VisibleSegment | None:
    """Visible samples of segment a-b (camera frame), one per image pixel of its projection
    (evenly spaced in the image, so their mean is the paper's per-pixel mean point).

    A sample is visible when it projects inside the image, in front of the camera, and some pixel
    within ``radius_px`` of it shows nothing nearer than the sample's own z (less
    ``tolerance_m``): an edge lies between two surfaces' pixels, so its own pixel may show either
    side, and at grazing angles neighbouring pixels differ by centimetres.
    """
    h, w = depth.shape
    if a[2] > 1e-3 and b[2] > 1e-3:
        pa, pb = _pinhole(np.stack([a, b]), intr)
        span = float(np.hypot(*(pb - pa)))
    else:
        span = 2.0 * (h + w)
    n = int(np.clip(span, 2, 4 * (h + w))) + 1
    t = np.linspace(0.0, 1.0, n)
    if a[2] > 1e-3 and b[2] > 1e-3:
        # Evenly spaced in the image (one sample per pixel), mapped back to the 3D segment:
        # perspective-correct interpolation, 1/z varies linearly in image space.
        wa, wb = (1.0 - t) / a[2], t / b[2]
        pts = (wa[:, None] * a + wb[:, None] * b) / (wa + wb)[:, None]
    else:
        pts = a[None, :] + t[:, None] * (b - a)[None, :]
        pts = pts[pts[:, 2] > 1e-3]
    if len(pts) == 0:
        return None
    px = _pinhole(pts, intr)
    col, row = np.rint(px[:, 0]).astype(np.int64), np.rint(px[:, 1]).astype(np.int64)
    inside = (col >= 0) & (col < w) & (row >= 0) & (row < h)
    seen = np.zeros(len(pts), dtype=bool)
    for dr in range(-radius_px, radius_px + 1):
        for dc in range(-radius_px, radius_px + 1):
            r, c = np.clip(row + dr, 0, h - 1), np.clip(col + dc, 0, w - 1)
            d = depth[r, c]
            seen |= inside & ((d <= 0) | (d >= pts[:, 2] - tolerance_m))
    if not seen.any():
        return None
    idx = np.flatnonzero(seen)
    seg = np.concatenate([px[idx[0]], px[idx[-1]]])
    return VisibleSegment(pts[seen], px[seen], seg, float(seen.sum() / n))
