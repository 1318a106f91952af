"""Line segments found in the depth image: the nosings that the colour image does not show.

Why: a nosing is a depth edge as much as an image edge. Where the tread's texture hides it, where
it is low in contrast (a dim stairwell, a distant flight), or behind clutter, the depth still has
it. In an image of how *level* each surface is, treads are bright, risers and depth jumps are dark
and every nosing and riser foot is a sharp, straight boundary, whatever the paint or the light.

How: every pixel gets the least-squares plane of its ``window_px`` neighbourhood, fitted in
inverse depth (a plane seen through a pinhole has an inverse depth linear in the pixel):
1/z = A (u - cx) + B (v - cy) + C, normal (A fx, B fy, C) in the camera frame (OpenCV optical:
x right, y down, z forward), turned to face the camera. Levelness is that normal's component
along up, clipped at 0, in [0, 1]: a tread or floor seen from above is 1; a riser, a wall or a
window straddling a depth jump is near 0, and so is a surface facing down (a shelf board's
underside, a ceiling), which is no tread. Holes are filled from their surroundings at growing
scales (a hole's border would otherwise be an edge), OpenCV's LSD finds the segments in the 8-bit
levelness image of the region, those with too little levelness contrast across them are
dropped, and each is snapped onto the break of the depth profile across it.

Pixels (u, v) = (column, row); depth in metres, holes 0, NaN or out of range.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from stairloc.inference.common.dataclass_config import (
    NON_NEGATIVE,
    OPEN_FRACTION,
    POSITIVE,
    choices,
    limits,
)
from stairloc.inference.geometry.camera import Intrinsics
from stairloc.inference.geometry.depth import segments_samples, valid_depth_mask
from stairloc.inference.lines.base import Segments

#: Box sizes (pixels) at which holes are filled from the surroundings, smallest first.
_FILL_SCALES = (5, 15, 45)


@dataclass(frozen=True)
class DepthEdgesConfig:
    """Segments from depth (section ``lines.depth_edges`` of the pipeline config)."""

    _limits = POSITIVE   # numeric fields without limits of their own

    #: When the depth image's segments join the line model's: ``fallback`` (only where the
    #: line model's alone give no staircase: most of the recall for a fraction of the time),
    #: ``always`` or ``never``.
    mode: str = field(default="fallback", metadata=choices("never", "fallback", "always"))
    #: Side (pixels) of the square over which each pixel's plane is fitted: larger is less
    #: noisy but rounds the boundaries of small steps seen far away.
    window_px: int = 7
    #: Share of a window's pixels that need a depth.
    min_support: float = field(default=0.5, metadata=limits(OPEN_FRACTION))
    #: A segment is kept where the levelness a few pixels to either side of it differs by at
    #: least this (mean along it; 0..1) ...
    min_contrast: float = field(default=0.4, metadata=limits(NON_NEGATIVE))
    #: ... that many pixels out.
    contrast_offset_px: float = 3.0
    #: A region larger than this (pixels, its longer side) is sampled every n-th pixel.
    max_side_px: int = 320
    #: Each half of a segment moves by up to this many pixels (times the stride) across itself
    #: onto the break in the depth profile (0: not moved): the levelness image's edge lies up
    #: to half a window off a crease, towards the surface facing the camera.
    snap_px: int = field(default=6, metadata=limits(NON_NEGATIVE))
    #: LSD's own image scale: the levelness image's edges are sharp and long, and half the
    #: resolution finds them at a third of the time of OpenCV's default 0.8.
    lsd_scale: float = 0.5


def levelness(depth: np.ndarray, intr: Intrinsics, up: np.ndarray,
              roi: tuple[int, int, int, int], cfg: DepthEdgesConfig,
              min_range_m: float, max_range_m: float) -> tuple[np.ndarray, np.ndarray]:
    """max(0, n . up) with n facing the camera (float32, 0 = upright, a depth jump or facing
    down, 1 = level and facing up) of the region ``roi`` =
    (x0, y0, x1, y1) of ``depth``, and where it is defined. ``up``: unit vector, camera frame.

    n is the normal of the least-squares plane 1/z = A u + B v + C over the valid pixels of a
    ``window_px`` square about each pixel (box-filtered moments; the fit is linear in the inverse
    depth, so depth noise moves the fitted value, not the normal's tilt, as in
    :func:`stairloc.inference.geometry.scene_gravity.patch_planes`).
    """
    x0, y0, x1, y1 = roi
    z = np.asarray(depth[y0:y1, x0:x1], dtype=np.float32)
    valid = valid_depth_mask(z, min_range_m, max_range_m)
    inv = np.zeros_like(z)
    np.divide(1.0, z, out=inv, where=valid)
    one = valid.astype(np.float32)
    # Pixel coordinates from the region's centre (small numbers: float32 moments stay exact
    # enough), zero where there is no depth.
    h, w = z.shape
    u = one * (np.arange(w, dtype=np.float32) - np.float32(0.5 * (w - 1)))[None, :]
    v = one * (np.arange(h, dtype=np.float32) - np.float32(0.5 * (h - 1)))[:, None]
    k = (cfg.window_px, cfg.window_px)

    def mean(a: np.ndarray) -> np.ndarray:
        return cv2.boxFilter(a, cv2.CV_32F, k, borderType=cv2.BORDER_REPLICATE)

    n1 = mean(one)
    good = n1 >= cfg.min_support
    safe = np.where(good, n1, np.float32(1.0))
    mu, mv, mw = mean(u) / safe, mean(v) / safe, mean(inv) / safe
    cuu = mean(u * u) / safe - mu * mu
    cuv = mean(u * v) / safe - mu * mv
    cvv = mean(v * v) / safe - mv * mv
    cuw = mean(u * inv) / safe - mu * mw
    cvw = mean(v * inv) / safe - mv * mw
    det = cuu * cvv - cuv * cuv
    good &= det > 0.25           # the valid pixels span two dimensions
    det = np.where(good, det, np.float32(1.0))
    a = (cvv * cuw - cuv * cvw) / det
    b = (cuu * cvw - cuv * cuw) / det
    # In image coordinates about the principal point: 1/z = a (u - cx) + b (v - cy) + c.
    uc = np.arange(x0, x1, dtype=np.float32)[None, :] - np.float32(intr.cx)
    vc = np.arange(y0, y1, dtype=np.float32)[:, None] - np.float32(intr.cy)
    uw = np.arange(w, dtype=np.float32)[None, :] - np.float32(0.5 * (w - 1))
    vw = np.arange(h, dtype=np.float32)[:, None] - np.float32(0.5 * (h - 1))
    c = mw - a * (mu - uw) - b * (mv - vw) - a * uc - b * vc
    nx, ny, nz = a * np.float32(intr.fx), b * np.float32(intr.fy), c
    norm = np.sqrt(nx * nx + ny * ny + nz * nz)
    good &= norm > 0
    up = np.asarray(up, dtype=np.float32)
    # (nx, ny, nz) . X = 1 on the plane: it points away from the camera. Facing the camera and
    # up is a tread or a floor seen from above; facing down (a board's underside seen from
    # below, a ceiling) is no tread, and counts as upright.
    level = np.maximum(-(nx * up[0] + ny * up[1] + nz * up[2]), 0.0)
    level = np.divide(level, norm, out=np.zeros_like(level), where=good)
    return level, good


def _fill(values: np.ndarray, good: np.ndarray) -> np.ndarray:
    """Undefined pixels take the mean of the defined ones around them, at growing scales; what
    is still undefined after the largest takes the mean of all (a flat fill makes no edges)."""
    values = np.where(good, values, 0.0).astype(np.float32)
    weight = good.astype(np.float32)
    for size in _FILL_SCALES:
        if weight.min() > 0:
            break
        bv = cv2.blur(values, (size, size), borderType=cv2.BORDER_REPLICATE)
        bw = cv2.blur(weight, (size, size), borderType=cv2.BORDER_REPLICATE)
        fill = (weight == 0) & (bw > 0.05)
        values[fill] = bv[fill] / bw[fill]
        weight[fill] = 1.0
    if weight.min() == 0:
        values[weight == 0] = float(values[weight > 0].mean()) if (weight > 0).any() else 0.5
    return values


class DepthEdgeDetector:
    """Segments [u0, v0, u1, v1] (full-image pixels) of the levelness image's edges; every
    score is 1 (LSD gives none)."""

    name = "depth_edges"

    def __init__(self) -> None:
        self._lsd: tuple[float, cv2.LineSegmentDetector] | None = None

    def _detector(self, scale: float) -> cv2.LineSegmentDetector:
        if self._lsd is None or self._lsd[0] != scale:
            self._lsd = (scale, cv2.createLineSegmentDetector(cv2.LSD_REFINE_STD, scale))
        return self._lsd[1]

    def detect(self, depth: np.ndarray, intr: Intrinsics, gravity: np.ndarray,
               roi: tuple[int, int, int, int] | None, cfg: DepthEdgesConfig,
               min_length_px: float = 15.0, min_range_m: float = 0.1,
               max_range_m: float = 10.0) -> Segments:
        """Segments at least ``min_length_px`` long in ``roi`` (the whole image when None) of
        ``depth`` (metres, holes outside [min_range_m, max_range_m]); ``gravity``: unit,
        pointing down, camera frame."""
        h, w = depth.shape
        x0, y0, x1, y1 = roi if roi is not None else (0, 0, w, h)
        if x1 - x0 < 8 or y1 - y0 < 8:
            return Segments.empty()
        # A large region (a near flight, big in the image) is looked at every stride-th pixel:
        # its steps are large too, and the time stays that of a region max_side_px across.
        stride = max(1, -(-max(x1 - x0, y1 - y0) // cfg.max_side_px))
        region = depth[y0:y1:stride, x0:x1:stride]
        sub = dataclasses.replace(intr, fx=intr.fx / stride, fy=intr.fy / stride,
                                  cx=(intr.cx - x0) / stride, cy=(intr.cy - y0) / stride,
                                  width=region.shape[1], height=region.shape[0])
        level, good = levelness(region, sub, -np.asarray(gravity, dtype=np.float64),
                                (0, 0, region.shape[1], region.shape[0]), cfg, min_range_m,
                                max_range_m)
        if not good.any():
            return Segments.empty()
        image = np.clip(_fill(level, good) * 255.0 + 0.5, 0, 255).astype(np.uint8)
        lines = self._detector(cfg.lsd_scale).detect(image)[0]
        if lines is None:
            return Segments.empty()
        xyxy = lines.reshape(-1, 4).astype(np.float32)
        length = np.hypot(xyxy[:, 2] - xyxy[:, 0], xyxy[:, 3] - xyxy[:, 1])
        xyxy = xyxy[length * stride >= min_length_px]
        xyxy = xyxy[_contrast(level, good, xyxy, cfg.contrast_offset_px) >= cfg.min_contrast]
        # Sample k of a strided region is pixel x0 + k * stride of the image.
        xyxy = xyxy * stride + np.array([x0, y0, x0, y0], np.float32)
        if cfg.snap_px > 0:
            xyxy = snap_to_break(depth, xyxy, cfg.snap_px * stride, min_range_m, max_range_m)
        return Segments(xyxy, np.ones(len(xyxy), np.float32))


def _contrast(level: np.ndarray, good: np.ndarray, xyxy: np.ndarray, offset_px: float
               ) -> np.ndarray:
    """Per segment (region pixels): the mean difference of the levelness ``offset_px`` to
    either side of it, over the samples where both sides are defined (0 where none is). A tread
    against a riser or a depth jump differs by most of 1; the streaks of a noisy depth image
    by little."""
    if not len(xyxy):
        return np.zeros(0, dtype=np.float32)
    pts, counts = segments_samples(xyxy, 2.0)
    owner = np.repeat(np.arange(len(xyxy)), counts)
    d = xyxy[:, 2:] - xyxy[:, :2]
    normal = np.column_stack((-d[:, 1], d[:, 0])) / np.maximum(
        np.hypot(d[:, 0], d[:, 1]), 1e-9)[:, None]
    h, w = level.shape
    sides, ok = [], np.ones(len(pts), dtype=bool)
    for sign in (1.0, -1.0):
        q = pts + sign * offset_px * normal[owner]
        col = np.clip(np.rint(q[:, 0]).astype(np.int64), 0, w - 1)
        row = np.clip(np.rint(q[:, 1]).astype(np.int64), 0, h - 1)
        sides.append(level[row, col])
        ok &= good[row, col]
    diff = np.where(ok, np.abs(sides[0] - sides[1]), 0.0)
    total = np.bincount(owner, weights=diff, minlength=len(xyxy))
    n = np.bincount(owner, weights=ok.astype(np.float64), minlength=len(xyxy))
    return np.divide(total, n, out=np.zeros(len(xyxy)), where=n > 0).astype(np.float32)



def snap_to_break(depth: np.ndarray, xyxy: np.ndarray, reach_px: float,
                  min_range_m: float = 0.1, max_range_m: float = 10.0) -> np.ndarray:
    """Segments [u0, v0, u1, v1] (image pixels) moved across themselves onto the break of the
    depth profile: where a tread meets its riser (a kink in inverse depth, which is linear
    across each plane), or where a nearer surface ends (a jump).

    Each sample's profile across the segment (``reach_px`` either way, inverse depth) is
    fitted by two lines, one each side of a candidate break; the break of least squared error
    summed over the samples of each half of the segment is that half's (between two pixels).
    A half whose profiles leave fewer than three pixels on a side is not moved.
    """
    xyxy = np.asarray(xyxy, dtype=np.float32).reshape(-1, 4)
    n = len(xyxy)
    reach = int(math.ceil(reach_px))
    if n == 0 or reach < 3:
        return xyxy
    h, w = depth.shape
    d = (xyxy[:, 2:] - xyxy[:, :2]).astype(np.float64)
    normal = np.column_stack((-d[:, 1], d[:, 0])) / np.maximum(
        np.hypot(d[:, 0], d[:, 1]), 1e-9)[:, None]
    pts, counts = segments_samples(xyxy, 2.0)
    owner = np.repeat(np.arange(n), counts)
    starts = np.concatenate(([0], np.cumsum(counts)[:-1]))
    half = ((np.arange(len(pts)) - starts[owner]) * 2 >= counts[owner]).astype(np.int64)
    offsets = np.arange(-reach, reach + 1, dtype=np.float64)
    q = pts[:, None, :] + offsets[None, :, None] * normal[owner][:, None, :]
    col = np.rint(q[..., 0]).astype(np.int64)
    row = np.rint(q[..., 1]).astype(np.int64)
    inside = (col >= 0) & (col < w) & (row >= 0) & (row < h)
    # Only the pixels read are checked (not the whole image, once per call).
    z = depth[row.clip(0, h - 1), col.clip(0, w - 1)]
    ok = inside & valid_depth_mask(z, min_range_m, max_range_m)
    wgt = ok.astype(np.float64)
    inv = np.where(ok, 1.0 / np.where(ok, z, 1.0), 0.0) * 1e3  # 1/km: O(1)
    o = np.broadcast_to(offsets, ok.shape)
    # Running sums along the profile: a line fit's squared error over any run of offsets.
    moments = [wgt, wgt * o, wgt * o * o, wgt * inv, wgt * inv * o, wgt * inv * inv]
    cum = [np.concatenate([np.zeros((len(pts), 1)), np.cumsum(m, axis=1)], axis=1)
           for m in moments]

    group = owner * 2 + half
    shift = _best_breaks(cum, offsets, group, 2 * n)
    shift = shift.reshape(n, 2)
    # Each end moves by its half's shift, extrapolated from the halves' centres (1/4, 3/4).
    s0 = 1.5 * shift[:, 0] - 0.5 * shift[:, 1]
    s1 = 1.5 * shift[:, 1] - 0.5 * shift[:, 0]
    out = xyxy.astype(np.float64).copy()
    out[:, :2] += s0[:, None] * normal
    out[:, 2:] += s1[:, None] * normal
    return out.astype(np.float32)


def _line_sse(cum: list[np.ndarray], lo: int, hi: int) -> tuple[np.ndarray, np.ndarray]:
    """Per profile, the squared error of the least-squares line over offsets [lo, hi) and its
    count, from the running sums ``cum`` of (w, w o, w o^2, w v, w v o, w v^2)."""
    s0, s1, s2, sw, swo, sww = (c[:, hi] - c[:, lo] for c in cum)
    var_o = s2 - s1 * s1 / np.maximum(s0, 1)
    cov = swo - s1 * sw / np.maximum(s0, 1)
    var_w = sww - sw * sw / np.maximum(s0, 1)
    err = var_w - np.divide(cov * cov, var_o, out=np.zeros_like(cov), where=var_o > 1e-9)
    return np.maximum(err, 0.0), s0


def _best_breaks(cum: list[np.ndarray], offsets: np.ndarray, group: np.ndarray,
                 n_groups: int) -> np.ndarray:
    """Per group of profiles (a segment's half), the offset (pixels, between two samples) of
    the two-line break of least error per profile judged; 0 where most of its profiles leave
    fewer than three pixels on a side of every break."""
    m = len(offsets)
    cuts = np.arange(3, m - 2)          # a break between offsets[c-1] and offsets[c]
    costs, enough = [], []
    for c in cuts:
        e0, n0 = _line_sse(cum, 0, c)
        e1, n1 = _line_sse(cum, c, m)
        costs.append(e0 + e1)
        enough.append((n0 >= 3) & (n1 >= 3))
    cost = np.stack(costs, axis=1)                      # (samples, cuts)
    fit = np.stack(enough, axis=1)
    total = np.zeros((n_groups, len(cuts)))
    np.add.at(total, group, np.where(fit, cost, 0.0))
    support = np.zeros((n_groups, len(cuts)))
    np.add.at(support, group, fit.astype(np.float64))
    samples = np.bincount(group, minlength=n_groups).astype(np.float64)
    # A break judged on most of the half's samples; the least error per sample judged.
    usable = support >= 0.5 * samples[:, None]
    per = np.where(usable, total / np.maximum(support, 1), np.inf)
    best = np.argmin(per, axis=1)
    moved = np.isfinite(per[np.arange(n_groups), best])
    return np.where(moved, 0.5 * (offsets[cuts[best] - 1] + offsets[cuts[best]]), 0.0)
