"""Depth sampled along an image segment, robust to holes and to flying pixels at depth edges.

A stair nosing is an image edge. Across it the depth either jumps (the nosing stands in front of
the next riser, or of the lower flight behind a brink) or bends (riser meets tread). Pixels right
on the edge are unreliable: depth cameras interpolate "flying pixels" between the two surfaces.
So each sample along the segment looks at a short run of pixels on each side of it,
``min_offset .. min_offset + window - 1`` pixels away along the segment normal (skipping the
pixel next to the edge, where flying pixels sit), and extrapolates each side's surface back to
the edge with a robust (Theil-Sen) slope (optionally stopping each side's run at the first
depth jump on it: the next nosing of a far flight may lie within it). Where the two sides
disagree by more than a depth jump, the nearer side is the nosing (the edge belongs to the
foreground surface); where they agree, the side whose depth changes least across the edge (the
surface facing the camera) is used. Then (``surface_band_px``) each segment's chosen surface is
fitted as one plane over the whole segment, a few pixels away from the edge where a stereo
matcher smears it, and extrapolated to the edge, where that plane is one surface and agrees
with the samples.

Pixels: (u, v) = (column, row). Depths: metres along camera z; 0, NaN, inf, or values outside
[min_range, max_range] are holes.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from stairloc.inference.common.dataclass_config import NON_NEGATIVE, POSITIVE, limits


@dataclass(frozen=True)
class DepthSamplingConfig:
    """How depth is read along a segment. Distances in pixels, depths in metres."""

    _limits = POSITIVE   # numeric fields without limits of their own

    window_px: int = 5
    min_offset_px: int = 2
    min_range_m: float = field(default=0.1, metadata=limits(NON_NEGATIVE))
    max_range_m: float = 10.0
    min_side_valid: int = 3
    #: A depth jump is at least this many metres, or this fraction of the depth, or 4 sigma.
    jump_abs_m: float = 0.04
    jump_rel: float = 0.03
    #: The sensor's depth noise: sigma(z) = noise_z2 * z^2 (1/m). Stereo cameras: the disparity
    #: error over focal length times baseline; 0.0022 is a D455 at 640x480 (0.08 px, 95 mm).
    #: With ``noise_from_frame`` this is the least noise assumed.
    noise_z2: float = 0.0022
    #: Measure each frame's noise on its own flat surfaces in the region
    #: (:mod:`~stairloc.inference.geometry.noise`, about 2 ms) and use it where it exceeds
    #: ``noise_z2``. Off by default: on the benchmark's renders with twice the noise (a D435's
    #: baseline) the wider thresholds found one more flight of 112 and made the errors larger
    #: (docs/method.md).
    noise_from_frame: bool = False
    #: Samples move up to this many pixels across the segment onto the depth edge (0: off).
    #: Off by default: it helps brinks seen far and level (a pixel of line offset is centimetres
    #: of depth there) but moved samples off nosings of yawed flights in the benchmark.
    snap_px: int = field(default=0, metadata=limits(NON_NEGATIVE))
    #: Each side's run of pixels stops at the first depth jump on it (:func:`_until_a_jump`).
    #: Off by default: it measures the far nosings of a descending flight seen from 1 m (a few
    #: pixels apart) right, but on the benchmark lost one flight of 109 and let a bench with a
    #: backrest in front of a shelf through in 2 of 80 corridor frames (docs/method.md).
    stop_at_jump: bool = False
    #: Each segment's depth from the surface beside it (:func:`_from_surfaces`): one plane
    #: fitted to the chosen side's pixels this many pixels from the edge, [near, far], and
    #: extrapolated to it, so a matcher's smear next to the edge does not tilt the nosing;
    #: [0, 0]: off, the default (the depth read beside each sample alone): on exact depth a
    #: band 4-8 px wide still reaches past a short riser's foot into the tread below it (a
    #: flight 3.5 m away with 14 cm rises gets a run 3.4 cm long), docs/method.md.
    surface_band_px: tuple[int, int] = field(default=(0, 0), metadata=limits(NON_NEGATIVE))

    def sigma(self, z: np.ndarray | float) -> np.ndarray | float:
        """1-sigma depth noise (metres) at depth z (metres)."""
        return self.noise_z2 * np.asarray(z) ** 2

    def jump(self, z: np.ndarray | float) -> np.ndarray | float:
        """The least depth change (metres) that is a jump at depth z (metres): ``jump_abs_m``,
        ``jump_rel`` of z or four sigma of noise, whichever is largest."""
        return np.maximum(np.maximum(self.jump_abs_m, self.jump_rel * np.asarray(z)),
                          4 * self.sigma(z))


def valid_depth_mask(depth: np.ndarray, min_range_m: float, max_range_m: float) -> np.ndarray:
    """True where a depth value (metres) is finite and within [min_range_m, max_range_m]."""
    with np.errstate(invalid="ignore"):
        return np.isfinite(depth) & (depth >= min_range_m) & (depth <= max_range_m)


def segments_samples(segments: np.ndarray, spacing_px: float = 1.0
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Points about ``spacing_px`` apart along each segment [u0, v0, u1, v1] (pixels), ends
    included, all segments stacked: (points (T, 2), count per segment (N,))."""
    segments = np.asarray(segments, dtype=np.float64).reshape(-1, 4)
    d = segments[:, 2:] - segments[:, :2]
    counts = np.maximum(2, np.ceil(np.hypot(d[:, 0], d[:, 1]) / spacing_px).astype(np.int64)
                        + 1)
    owner = np.repeat(np.arange(len(segments)), counts)
    starts = np.concatenate(([0], np.cumsum(counts)[:-1]))
    t = (np.arange(owner.size) - starts[owner]) / (counts[owner] - 1)
    return segments[owner, :2] + t[:, None] * d[owner], counts


def segment_samples(segment: np.ndarray, spacing_px: float = 1.0) -> np.ndarray:
    """Points (n, 2) about ``spacing_px`` apart along segment [u0, v0, u1, v1], ends included."""
    return segments_samples(segment, spacing_px)[0]


def _nanmedian(a: np.ndarray, axis: int = 1) -> np.ndarray:
    """Median along axis 1 of a 2-D array ignoring NaN (NaN where a row has none).

    numpy's nanmedian goes through masked arrays for small rows and is ~20x slower here.
    """
    assert axis == 1 and a.ndim == 2
    s = np.sort(a, axis=1)                     # NaN sorts last
    n = np.sum(~np.isnan(a), axis=1)
    lo = np.maximum((n - 1) // 2, 0)
    hi = np.minimum(n // 2, a.shape[1] - 1)
    rows = np.arange(a.shape[0])
    med = 0.5 * (s[rows, lo] + s[rows, hi])
    return np.where(n > 0, med, np.nan)


def _blocks_median(flat: np.ndarray, sizes: np.ndarray) -> np.ndarray:
    """The median ignoring NaN of each block of ``flat`` (1-D; blocks of ``sizes`` values one
    after another), all in one pass: (len(sizes),), NaN where a block has no value."""
    padded = np.full((len(sizes), int(sizes.max())), np.nan)
    padded[np.repeat(np.arange(len(sizes)), sizes),
           np.arange(int(sizes.sum())) - np.repeat(np.cumsum(sizes) - sizes, sizes)] = flat
    return _nanmedian(padded, axis=1)


def ragged_median(values: list[np.ndarray]) -> np.ndarray:
    """The median of each 1-D array of ``values`` (non-empty, no NaN), all in one pass: what
    ``np.median`` gives each, bit for bit, without a call per array."""
    return _blocks_median(np.concatenate(values), np.array([len(v) for v in values]))


def _side_at_edge(values: np.ndarray, offsets: np.ndarray, min_valid: int, noise_z2: float
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Extrapolate one side's depths ``values`` (n, w), seen at perpendicular distances
    ``offsets`` (n, w) pixels from the edge, back to the edge (offset 0).

    The fit is in inverse depth, which is exactly affine in image coordinates on a plane (a
    tread seen at a grazing angle is far from linear in depth). Theil-Sen: the median of
    pairwise slopes, so a stray value does not tilt it. Returns (depth at the edge, |slope|
    of inverse depth per pixel, median depth of a side with too few values), NaN where not
    defined.
    """
    inv = 1.0 / values
    i, j = np.triu_indices(values.shape[1], k=1)
    do = offsets[:, j] - offsets[:, i]
    with np.errstate(divide="ignore", invalid="ignore"):
        slopes = np.where(np.abs(do) > 0.3, (inv[:, j] - inv[:, i]) / do, np.nan)
    slope = _nanmedian(slopes, axis=1)
    intercept = _nanmedian(inv - slope[:, None] * offsets, axis=1)
    n_valid = np.sum(np.isfinite(values), axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        z0 = 1.0 / intercept
        # A side whose pixels do not lie on one smooth surface (the window crosses another
        # edge) cannot be extrapolated: its median residual must stay within a few millimetres
        # (or twice the sensor's noise).
        resid = _nanmedian(np.abs(inv - intercept[:, None] - slope[:, None] * offsets), axis=1)
        smooth = resid * z0**2 <= np.maximum(np.maximum(0.005, 0.002 * z0), 2 * noise_z2 * z0**2)
    enough = (n_valid >= min_valid) & smooth & (intercept > 0)
    edge = np.where(enough & np.isfinite(slope), z0, np.nan)
    # A side with a few valid pixels is evidence of a surface there, not enough to measure it.
    partial = np.where((n_valid > 0) & ~enough, _nanmedian(values, axis=1), np.nan)
    return edge, np.abs(slope), partial


def _until_a_jump(values: np.ndarray, cfg: DepthSamplingConfig) -> np.ndarray:
    """One side's window (n, w), ordered outwards from the edge, cut (NaN) from the first
    depth jump between neighbouring pixels on.

    Far nosings of a descending flight lie a few pixels apart in the image, each in front of
    the next step's tread: a window reaching past the next nosing reads a nearer tread as this
    one's surface. A jump is a change larger than a depth edge's (``jump_abs_m``,
    ``jump_rel`` or four sigma of noise) and than three times the window's own typical change
    (a tread seen at a grazing angle changes by centimetres a pixel); holes neither jump nor
    cut."""
    v = values
    filled = v.copy()
    for k in range(1, v.shape[1]):        # a hole takes the last depth before it
        filled[:, k] = np.where(np.isfinite(v[:, k]), v[:, k], filled[:, k - 1])
    step = np.abs(np.diff(filled, axis=1))
    near = np.fmin(filled[:, :-1], filled[:, 1:])
    typical = _nanmedian(np.where(np.isfinite(step), step, np.nan), axis=1)
    with np.errstate(invalid="ignore"):
        limit = np.maximum(cfg.jump(near), 3.0 * typical[:, None])
        jump = step > limit
    cut = np.cumsum(jump, axis=1) > 0
    return np.where(np.concatenate((np.zeros((len(v), 1), bool), cut), axis=1), np.nan, v)


def _read_depth(depth: np.ndarray, col: np.ndarray, row: np.ndarray,
                cfg: DepthSamplingConfig) -> np.ndarray:
    """Depth (float64, metres) at integer pixels (col, row) of any shape; NaN outside the image
    or where the value is a hole. Only the pixels read are checked, not the whole image."""
    h, w = depth.shape
    inside = (col >= 0) & (col < w) & (row >= 0) & (row < h)
    vals = depth[np.clip(row, 0, h - 1), np.clip(col, 0, w - 1)].astype(np.float64)
    ok = inside & valid_depth_mask(vals, cfg.min_range_m, cfg.max_range_m)
    return np.where(ok, vals, np.nan)


def _edge_offset(depth: np.ndarray, pts: np.ndarray, normal: np.ndarray,
                 cfg: DepthSamplingConfig) -> tuple[np.ndarray, np.ndarray]:
    """Where, along the normal and within ``snap_px`` of each sample, the depth jumps.

    A line detector places an edge to a pixel or two; on a floor seen at a grazing angle (a
    brink) one pixel is several centimetres of depth. So where the depth across the sample
    jumps, the sample moves to the middle of the largest jump (between the two pixels); where it
    does not (a crease), it stays. Returns the offsets in pixels (n,) and on which side the
    nearer surface lies (n,): +1 along the normal, -1 against it, 0 where there is no jump.
    """
    o = np.arange(-cfg.snap_px, cfg.snap_px + 1, dtype=np.float64)
    q = pts[:, None, :] + o[None, :, None] * normal[:, None, :]
    d = _read_depth(depth, np.rint(q[..., 0]).astype(np.int64),
                    np.rint(q[..., 1]).astype(np.int64), cfg)
    step = np.abs(np.diff(d, axis=1))
    step = np.where(np.isfinite(step), step, -1.0)
    k = np.argmax(step, axis=1)
    big = step[np.arange(len(k)), k]
    near = np.fmin(d[np.arange(len(k)), k], d[np.arange(len(k)), k + 1])
    # A discontinuity stands out from the surface's own pixel-to-pixel change: a tread seen at
    # a grazing angle changes by centimetres per pixel everywhere, which is no edge.
    others = np.where(np.arange(step.shape[1])[None, :] == k[:, None], np.nan,
                      np.where(step >= 0, step, np.nan))
    typical = _nanmedian(others, axis=1)
    with np.errstate(invalid="ignore"):
        jump = (big > cfg.jump(near)) & ~(big <= 3.0 * typical)
    rows = np.arange(len(k))
    near_side = np.where(d[rows, k + 1] < d[rows, k], 1, -1)
    # The jump may be from the far surface to a flying pixel: the edge is where the near surface
    # itself ends, the first pixel (walking from the jump towards the near side) nearer than
    # half-way between the two sides' depths.
    idx = np.arange(len(o))[None, :]
    on_near = np.where(near_side[:, None] > 0, idx > k[:, None], idx <= k[:, None])
    near_level = _nanmedian(np.where(on_near, d, np.nan), axis=1)
    far_level = _nanmedian(np.where(on_near, np.nan, d), axis=1)
    with np.errstate(invalid="ignore"):
        level = on_near & (d < 0.5 * (near_level + far_level)[:, None])
    first = np.where(near_side > 0, np.argmax(level, axis=1),
                     len(o) - 1 - np.argmax(level[:, ::-1], axis=1))
    edge = np.where(near_side > 0, o[first] - 0.5, o[first] + 0.5)
    found = jump & level.any(axis=1)
    return np.where(found, edge, 0.0), np.where(found, near_side, 0)


def sample_segment_depth(depth: np.ndarray, segment: np.ndarray,
                         cfg: DepthSamplingConfig = DepthSamplingConfig()
                         ) -> tuple[np.ndarray, np.ndarray]:
    """Robust depth at ~1 px steps along one image segment; see :func:`sample_segments_depth`."""
    return sample_segments_depth(depth, np.asarray(segment).reshape(1, 4), cfg)[0]


def sample_segments_depth(depth: np.ndarray, segments: np.ndarray,
                          cfg: DepthSamplingConfig = DepthSamplingConfig(),
                          with_floor: bool = False) -> list[tuple]:
    """Robust depth at ~1 px steps along each image segment, all segments in one pass.

    Args:
        depth: (H, W) depth image, metres (z), holes as 0 / NaN / out of range.
        segments: (N, 4) [u0, v0, u1, v1] in pixels of that image.
        with_floor: also return, per segment, the least per-sample depth error (metres) its
            samples stand for: where they come from a fitted surface (``surface_band_px``) they
            lie on one line whatever the noise, so a line through them must not report a
            smaller residual than this (0 where the samples are read beside the edge).
    Returns:
        Per segment, (pixels (n, 2), depth (n,)) of the samples that got a depth (maybe empty),
        and the floor (metres) as a third item with ``with_floor``.
    """
    segments = np.asarray(segments, dtype=np.float64).reshape(-1, 4)
    if len(segments) == 0:
        return []
    pts, counts = segments_samples(segments)
    d = segments[:, 2:] - segments[:, :2]
    normals = np.column_stack((-d[:, 1], d[:, 0])) / np.maximum(
        np.hypot(d[:, 0], d[:, 1]), 1e-9)[:, None]
    normal = np.repeat(normals, counts, axis=0)
    offsets = np.arange(cfg.min_offset_px, cfg.min_offset_px + cfg.window_px, dtype=np.float64)
    near_side = np.zeros(len(pts), dtype=int)
    if cfg.snap_px > 0:
        shift, near_side = _edge_offset(depth, pts, normal, cfg)
        pts = pts + shift[:, None] * normal

    # Both sides in one pass: rows [0, T) look along the normal, rows [T, 2T) against it.
    signed = np.concatenate((offsets, -offsets))
    q = pts[:, None, :] + signed[None, :, None] * normal[:, None, :]          # (T, 2w, 2)
    col = np.rint(q[..., 0]).astype(np.int64)
    row = np.rint(q[..., 1]).astype(np.int64)
    vals = _read_depth(depth, col, row, cfg)
    # The true distance of each (rounded) pixel from the segment, not the nominal offset.
    dist = np.abs((col - pts[:, None, 0]) * normal[:, None, 0]
                  + (row - pts[:, None, 1]) * normal[:, None, 1])
    w = len(offsets)
    if cfg.stop_at_jump:
        vals = np.concatenate((_until_a_jump(vals[:, :w], cfg), _until_a_jump(vals[:, w:], cfg)),
                              axis=1)
    edge, slope, partial = _side_at_edge(np.concatenate((vals[:, :w], vals[:, w:])),
                                         np.concatenate((dist[:, :w], dist[:, w:])),
                                         cfg.min_side_valid, cfg.noise_z2)
    n = len(pts)
    da, sa, pa = edge[:n], slope[:n], partial[:n]
    db, sb, pb = edge[n:], slope[n:], partial[n:]

    near = np.fmin(da, db)  # fmin: the other side where one is NaN
    jump = cfg.jump(near)
    flatter = np.where(sa <= sb, da, db)
    flatter = np.where(np.isfinite(flatter), flatter, near)
    with np.errstate(invalid="ignore"):
        out = np.where(np.abs(da - db) > jump, near, flatter)
        # Where the jump was seen, the edge belongs to the surface on its near side: that side's
        # value or nothing (never the far side's because the near one is a hole).
        out = np.where(near_side > 0, da, np.where(near_side < 0, db, out))
        # One side measured, the other only glimpsed: if the glimpse is nearer, the measured side
        # may be the background; the sample is undecided and dropped.
        glimpse = np.fmin(pa, pb)
        out = np.where(np.isfinite(glimpse) & (glimpse < out - jump), np.nan, out)
        ok = np.isfinite(out) & (out >= cfg.min_range_m) & (out <= cfg.max_range_m)
    cuts = np.cumsum(counts)[:-1]
    floor = np.zeros(len(counts))
    if cfg.surface_band_px[1] > 0:
        side = np.where(ok & (out == da), 1, np.where(ok & (out == db), -1, 0))
        out, floor = _from_surfaces(depth, pts, normal, counts, out, ok, side, cfg)
    parts = [(p[k], o[k]) for p, o, k in zip(np.split(pts, cuts), np.split(out, cuts),
                                              np.split(ok, cuts), strict=True)]
    if with_floor:
        return [(p, o, float(f)) for (p, o), f in zip(parts, floor, strict=True)]
    return parts


def _plane_fits(terms: np.ndarray, keep: np.ndarray, starts: np.ndarray, enough: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per segment, the least-squares plane 1/z = a u + b v + c through the pixels ``keep``
    (T, B) of its rows: (coefficients (N, 3), pixels used (N,), solvable (N,)). ``terms``
    (T, B, 9): u u, u v, u, v v, v, 1, u/z, v/z, 1/z per pixel."""
    sums = np.add.reduceat(np.einsum("tb,tbk->tk", keep.astype(np.float64), terms),
                           starts, axis=0)
    n_seg = len(starts)
    normal_eq = np.empty((n_seg, 3, 3))
    for k, (i, j) in enumerate(((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))):
        normal_eq[:, i, j] = normal_eq[:, j, i] = sums[:, k]
    n_kept = sums[:, 5]
    solvable = enough & (n_kept >= 10) & (np.abs(np.linalg.det(normal_eq)) > 1e-9)
    eye = np.broadcast_to(np.eye(3), normal_eq.shape)
    coef = np.linalg.solve(np.where(solvable[:, None, None], normal_eq, eye),
                           np.where(solvable[:, None], sums[:, 6:], 0.0)[..., None])[..., 0]
    return coef, n_kept, solvable


def _segment_median(values: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Per segment, the median ignoring NaN of its rows' values (T, k) (rows stacked segment
    after segment, ``counts`` rows each): (N,), NaN where a segment has none."""
    flat = values.reshape(len(values), -1)
    return _blocks_median(flat.reshape(-1), counts * flat.shape[1])


def _from_surfaces(depth: np.ndarray, pts: np.ndarray, normal: np.ndarray, counts: np.ndarray,
                   out: np.ndarray, ok: np.ndarray, side: np.ndarray, cfg: DepthSamplingConfig
                   ) -> tuple[np.ndarray, np.ndarray]:
    """The segments' edge depths ``out`` (T,) replaced by the surface beside each segment, where
    that surface is measured (all segments at once; rows stacked segment after segment), and
    per segment (N,) the per-sample depth error (metres) those samples stand for, 0 where a
    segment keeps its own: the plane's residual spread at the segment's depth over the square
    root of the band pixels per sample (a line through that many independent samples with
    that error has the plane's slope error).

    A stereo matcher smears a depth edge over its window, and its error changes along the
    segment, so depths read a few pixels from the edge tilt the nosing's 3D line. The surface on
    the side most of a segment's samples chose (``side``: +1 along ``normal``, -1 against it;
    the nearer surface, or the one facing the camera) is fitted as one plane over the whole
    segment, ``surface_band_px`` pixels from the edge (each row of pixels stopping at the first
    depth jump), in inverse depth (affine in the pixel coordinates on a plane, its noise the
    same at every depth), robustly (three rounds, residuals within 3 sigma), and extrapolated
    to the edge. A segment keeps its own samples where its band is not one plane (the band's
    residuals, averaged at each distance from the edge, bend: a riser a few pixels high and the
    tread below its foot), where the plane disagrees with them by more than a depth jump
    (median), or where its band has too few pixels; and a sample off the plane by more than 3
    sigma of noise and than its segment's usual difference keeps its own depth."""
    n_seg = len(counts)
    owner = np.repeat(np.arange(n_seg), counts)
    n_a = np.bincount(owner, weights=side > 0, minlength=n_seg)
    n_b = np.bincount(owner, weights=side < 0, minlength=n_seg)
    sign = np.where(n_a >= n_b, 1.0, -1.0)[owner]
    lo, hi = cfg.surface_band_px
    offs = np.arange(cfg.min_offset_px, hi + 1, dtype=np.float64)
    q = pts[:, None, :] + (sign[:, None] * offs[None, :])[..., None] * normal[:, None, :]
    col = np.rint(q[..., 0]).astype(np.int64)
    row = np.rint(q[..., 1]).astype(np.int64)
    band = offs >= lo
    vals = _until_a_jump(_read_depth(depth, col, row, cfg), cfg)[:, band]
    u, v = col[:, band].astype(np.float64), row[:, band].astype(np.float64)
    good = np.isfinite(vals)
    with np.errstate(divide="ignore"):
        inv = np.where(good, 1.0 / np.where(good, vals, 1.0), 0.0)
    starts = np.concatenate(([0], np.cumsum(counts)[:-1]))
    enough = (np.maximum(n_a, n_b) >= 5) & (
        np.add.reduceat(good.sum(axis=1), starts) >= np.maximum(10, 2 * counts))
    # Per pixel: the normal equations' terms (u u, u v, u, v v, v, 1) and right side (u, v, 1)
    # times 1/z, summed per segment over the pixels kept.
    terms = np.stack((u * u, u * v, u, v * v, v, np.ones_like(u), u * inv, v * inv, inv),
                     axis=-1)
    keep = good
    for _ in range(3):
        coef, n_kept, solvable = _plane_fits(terms, keep, starts, enough)
        enough &= solvable
        c = coef[owner]
        r = inv - (c[:, 0:1] * u + c[:, 1:2] * v + c[:, 2:3])
        # The residuals' spread: 1.25 x their mean absolute value (sigma, for Gaussian noise).
        spread = 1.25 * np.add.reduceat(np.where(keep, np.abs(r), 0.0).sum(axis=1),
                                        starts) / np.maximum(n_kept, 1.0)
        sigma = np.maximum(spread, 0.25 * cfg.noise_z2)
        keep = good & (np.abs(r) <= 3.0 * sigma[owner][:, None])
    # One plane leaves no trend with the distance from the edge: the mean residual at each
    # distance stays within 4 of its own standard errors (pixels along a segment counted five
    # to one: a matcher's errors are correlated over its window) and half a sensor sigma.
    k = keep.astype(np.float64)
    n_at = np.add.reduceat(k, starts, axis=0)                           # (N, B)
    mean_at = np.add.reduceat(np.where(keep, r, 0.0), starts, axis=0) / np.maximum(n_at, 1.0)
    se_at = sigma[:, None] / np.sqrt(np.maximum(n_at / 5.0, 1.0))
    bent = np.any((n_at >= 5) & (np.abs(mean_at) > np.maximum(4.0 * se_at,
                                                              0.5 * cfg.noise_z2)), axis=1)
    c = coef[owner]
    pred_inv = c[:, 0] * pts[:, 0] + c[:, 1] * pts[:, 1] + c[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        pred = np.where(pred_inv > 0, 1.0 / pred_inv, np.nan)
    both = ok & np.isfinite(pred) & enough[owner]
    n_both = np.bincount(owner, weights=both, minlength=n_seg)
    z = np.nan_to_num(_segment_median(np.where(both, out, np.nan)[:, None], counts), nan=1.0)
    miss = _segment_median(np.where(both, np.abs(pred - out), np.nan)[:, None], counts)
    with np.errstate(invalid="ignore"):
        agree = ~bent & (n_both >= 5) & (miss <= cfg.jump(z))
    per_sample = np.maximum(n_kept / np.maximum(counts, 1), 1.0)
    floor = np.where(agree, sigma * z**2 / np.sqrt(per_sample), 0.0)
    # Per sample too: where the segment runs off its surface (past the flight's side onto a
    # wall), its own depth stays, so the line through it still sees where the nosing ends. An
    # outlier: off the plane by more than 3 sigma of the sensor's noise and than the segment's
    # usual difference (a smeared edge differs all along it) by 4 of its spreads.
    diff = np.abs(pred - out)
    usual = 1.4826 * _segment_median(np.where(both, np.abs(diff - miss[owner]), np.nan)[:, None],
                                     counts)
    with np.errstate(invalid="ignore"):
        same = diff <= np.maximum(3.0 * cfg.sigma(out), (miss + 4.0 * usual)[owner])
    return np.where(both & agree[owner] & same, pred, out), floor


def sample_behind(depth: np.ndarray, segment: np.ndarray, direction: np.ndarray,
                  distance_px: tuple[int, int], cfg: DepthSamplingConfig = DepthSamplingConfig()
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Depths in a band beside a segment, ``distance_px`` = (near, far) pixels away.

    ``direction`` is the unit image vector pointing to the side to look at. Used to measure the
    drop behind a brink. Returns (pixels (n, 2), depths (n,)) of the band's pixels inside the
    image, NaN where the depth is not valid.
    """
    h, w = depth.shape
    pts = segment_samples(segment, spacing_px=2.0)
    offs = np.arange(distance_px[0], distance_px[1] + 1, dtype=np.float64)
    q = pts[:, None, :] + offs[None, :, None] * np.asarray(direction)[None, None, :]
    q = q.reshape(-1, 2)
    col, row = np.rint(q[:, 0]).astype(np.int64), np.rint(q[:, 1]).astype(np.int64)
    inside = (col >= 0) & (col < w) & (row >= 0) & (row < h)
    col, row, q = col[inside], row[inside], q[inside]
    vals = depth[row, col].astype(np.float64)
    ok = valid_depth_mask(vals, cfg.min_range_m, cfg.max_range_m)
    return q, np.where(ok, vals, np.nan)
