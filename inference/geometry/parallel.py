"""RANSAC selection of the parallel majority among image segments (the paper's hypothesis 1).

Two consensus models, both scored by the total length of their inlier segments:

* ``angle``: one image direction; a segment is an inlier when its angle modulo 180 deg is within
  the tolerance (the paper's slope RANSAC).
* ``vanishing_point``: one homogeneous vanishing point, finite or at infinity; a segment is an
  inlier when its own line points at it. Parallel 3D nosings seen obliquely converge in the image,
  so this keeps them where a single angle cannot; a vanishing point at infinity is the angle model.

Segments are (N, 4) arrays of [u0, v0, u1, v1] pixels.
"""

from __future__ import annotations

from itertools import combinations

import numpy as np


def segment_angles(segments: np.ndarray) -> np.ndarray:
    """Axial angle of each segment in radians, in [0, pi) (the image y axis points down)."""
    s = np.asarray(segments, dtype=np.float64).reshape(-1, 4)
    return np.mod(np.arctan2(s[:, 3] - s[:, 1], s[:, 2] - s[:, 0]), np.pi)


def segment_lengths(segments: np.ndarray) -> np.ndarray:
    s = np.asarray(segments, dtype=np.float64).reshape(-1, 4)
    return np.hypot(s[:, 2] - s[:, 0], s[:, 3] - s[:, 1])


def axial_difference(a: np.ndarray, b: np.ndarray | float) -> np.ndarray:
    """|a - b| for axial angles (theta and theta + pi are the same line), radians in [0, pi/2]."""
    d = np.mod(np.asarray(a) - b, np.pi)
    return np.minimum(d, np.pi - d)


def _hypotheses(n: int, k: int, iterations: int, rng: np.random.Generator) -> list[tuple[int, ...]]:
    """All k-subsets of range(n) when there are few, else ``iterations`` random ones."""
    total = 1
    for i in range(k):
        total = total * (n - i) // (i + 1)
    if total <= iterations:
        return list(combinations(range(n), k))
    if k == 1:
        return [(int(i),) for i in rng.integers(0, n, iterations)]
    if k == 2:  # vectorised: j differs from i
        i = rng.integers(0, n, iterations)
        j = (i + rng.integers(1, n, iterations)) % n
        return list(zip(i.tolist(), j.tolist(), strict=True))
    return [tuple(rng.choice(n, size=k, replace=False)) for _ in range(iterations)]


def ransac_parallel_angle(segments: np.ndarray, tolerance_rad: float, iterations: int = 500,
                          seed: int = 0) -> np.ndarray:
    """Boolean inlier mask of the longest-total set of segments sharing one image angle."""
    n = len(segments)
    if n == 0:
        return np.zeros(0, dtype=bool)
    ang, length = segment_angles(segments), segment_lengths(segments)
    rng = np.random.default_rng(seed)
    best, best_score = np.zeros(n, dtype=bool), -1.0
    for (i,) in _hypotheses(n, 1, iterations, rng):
        inl = axial_difference(ang, ang[i]) <= tolerance_rad
        score = float(length[inl].sum())
        if score > best_score:
            best, best_score = inl, score
    # Refit on the consensus (length-weighted axial mean) and take its inliers once more.
    mean = 0.5 * np.angle(np.sum(length[best] * np.exp(2j * ang[best])))
    refit = axial_difference(ang, mean) <= tolerance_rad
    return refit if length[refit].sum() >= best_score else best


def _homogeneous_lines(segments: np.ndarray) -> np.ndarray:
    s = np.asarray(segments, dtype=np.float64).reshape(-1, 4)
    p = np.column_stack((s[:, 0], s[:, 1], np.ones(len(s))))
    q = np.column_stack((s[:, 2], s[:, 3], np.ones(len(s))))
    lines = np.cross(p, q)
    return lines / np.linalg.norm(lines[:, :2], axis=1, keepdims=True).clip(1e-12)


def vanishing_point_residual(segments: np.ndarray, vp: np.ndarray) -> np.ndarray:
    """Angle (radians, [0, pi/2]) between each segment and the ray from its midpoint to ``vp``.

    ``vp`` is homogeneous (x, y, w), w = 0 a direction at infinity; (3,) gives (N,), and a stack
    of hypotheses (H, 3) gives (H, N).
    """
    s = np.asarray(segments, dtype=np.float64).reshape(-1, 4)
    v = np.atleast_2d(np.asarray(vp, dtype=np.float64))
    mid = 0.5 * (s[:, :2] + s[:, 2:])
    to_x = v[:, None, 0] - v[:, None, 2] * mid[None, :, 0]
    to_y = v[:, None, 1] - v[:, None, 2] * mid[None, :, 1]
    seg_dir = s[:, 2:] - s[:, :2]
    cross = np.abs(seg_dir[None, :, 0] * to_y - seg_dir[None, :, 1] * to_x)
    dot = np.abs(seg_dir[None, :, 0] * to_x + seg_dir[None, :, 1] * to_y)
    out = np.arctan2(cross, dot)
    return out[0] if np.ndim(vp) == 1 else out


def ransac_vanishing_point(segments: np.ndarray, tolerance_rad: float, iterations: int = 500,
                           seed: int = 0) -> np.ndarray:
    """Boolean inlier mask of the longest-total set of segments through one vanishing point."""
    n = len(segments)
    if n < 2:
        return np.ones(n, dtype=bool)
    lines, length = _homogeneous_lines(segments), segment_lengths(segments)
    rng = np.random.default_rng(seed)
    pairs = np.asarray(_hypotheses(n, 2, iterations, rng), dtype=np.int64).reshape(-1, 2)
    vps = np.cross(lines[pairs[:, 0]], lines[pairs[:, 1]])
    norm = np.linalg.norm(vps, axis=1)
    vps = vps[norm > 0] / norm[norm > 0, None]
    if len(vps) == 0:
        return ransac_parallel_angle(segments, tolerance_rad, iterations, seed)
    inliers = vanishing_point_residual(segments, vps) <= tolerance_rad      # (H, N)
    scores = inliers @ length
    best_h = int(np.argmax(scores))
    best, best_score = inliers[best_h], float(scores[best_h])
    if best.sum() >= 2:
        # Least-squares vanishing point of the consensus: the smallest singular vector of the
        # length-weighted line matrix; keep it only if it does not lose support.
        a = lines[best] * length[best, None]
        vp = np.linalg.svd(a)[2][-1]
        refit = vanishing_point_residual(segments, vp) <= tolerance_rad
        if length[refit].sum() >= best_score:
            return refit
    return best


def select_parallel(segments: np.ndarray, method: str, tolerance_deg: float,
                    iterations: int = 500, seed: int = 0) -> np.ndarray:
    """Inlier mask of the parallel majority by ``method`` ('angle' or 'vanishing_point')."""
    tol = np.deg2rad(tolerance_deg)
    if method == "angle":
        return ransac_parallel_angle(segments, tol, iterations, seed)
    if method == "vanishing_point":
        return ransac_vanishing_point(segments, tol, iterations, seed)
    raise ValueError(f"parallel method must be 'angle' or 'vanishing_point', not {method!r}")


def merge_collinear(segments: np.ndarray, angle_tolerance_deg: float = 2.0,
                    distance_px: float = 2.0, gap_px: float = 12.0
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Join segments that continue one another (LSD and M-LSD split long edges at texture).

    Two segments merge when their angles differ by at most ``angle_tolerance_deg`` (more for a
    piece so short that its own angle is uncertain), both ends of
    the shorter lie within ``distance_px`` of the longer one's line, and the gap between them
    along it is at most ``gap_px``. The merged segment spans the extreme projections of all
    ends onto the longest member's line. Repeats until nothing merges.

    Returns (merged (M, 4), label (N,)): input segment k is part of merged segment label[k].
    """
    segs = np.asarray(segments, dtype=np.float64).reshape(-1, 4).copy()
    label = np.arange(len(segs))
    while len(segs) > 1:
        merged, group = _merge_pass(segs, np.deg2rad(angle_tolerance_deg), distance_px, gap_px)
        label = group[label]
        done = len(merged) == len(segs)
        segs = merged
        if done:
            break
    return segs.reshape(-1, 4), label


def _similar_angles(ang: np.ndarray, tol: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every pair (i, j) with axial_difference(ang[j], ang[i]) <= tol[j] (radians, tol below
    pi / 2), ordered by i then j: a window around each angle in the sorted angles (repeated
    at -pi and +pi for the wrap), then the exact test on the pairs it gives."""
    n = len(ang)
    a = np.mod(ang, np.pi)
    order = np.argsort(a, kind="stable")
    ext = np.concatenate((a[order] - np.pi, a[order], a[order] + np.pi))
    owner = np.tile(order, 3)
    lo = np.searchsorted(ext, a - tol - 1e-9, side="left")
    hi = np.searchsorted(ext, a + tol + 1e-9, side="right")
    counts = hi - lo
    jj = np.repeat(np.arange(n), counts)
    starts = np.repeat(lo - np.concatenate(([0], np.cumsum(counts)[:-1])), counts)
    ii = owner[starts + np.arange(len(jj))]
    ok = axial_difference(ang[jj], ang[ii]) <= tol[jj]
    ii, jj = ii[ok], jj[ok]
    first = np.lexsort((jj, ii))
    return ii[first], jj[first]


def _merge_pass(segs: np.ndarray, tol: float, distance_px: float, gap_px: float
                ) -> tuple[np.ndarray, np.ndarray]:
    """One round of joining, longest pieces first: (merged (M, 4), group (N,) of each piece)."""
    n = len(segs)
    ang, length = segment_angles(segs), segment_lengths(segs)
    # A short piece's angle is uncertain: allow what ``distance_px`` at its ends implies.
    tol_j = np.maximum(tol, np.arctan2(2.0 * distance_px, np.maximum(length, 1e-9)))
    # The pairs whose angles agree (found by sorting, not by comparing every pair); for those
    # only, whether
    # both of j's ends lie near i's line (neither depends on the span that grows as pieces
    # join) and where they lie along it.
    ii, jj = _similar_angles(ang, tol_j)
    p0 = segs[:, :2]
    d = (segs[:, 2:] - p0) / np.maximum(length, 1e-9)[:, None]
    normal = np.column_stack((-d[:, 1], d[:, 0]))
    rel = segs[jj].reshape(-1, 2, 2) - p0[ii][:, None, :]                # (pair, end, 2)
    off = np.abs(np.einsum("pek,pk->pe", rel, normal[ii])).max(axis=1)
    along = np.einsum("pek,pk->pe", rel, d[ii])
    near = off <= distance_px
    candidates: list[list[tuple[int, float, float]]] = [[] for _ in range(n)]
    for i, j, lo, hi in zip(ii[near].tolist(), jj[near].tolist(),
                            along.min(axis=1)[near].tolist(), along.max(axis=1)[near].tolist(),
                            strict=True):
        candidates[i].append((j, lo, hi))     # j in index order (np.nonzero is row-major)
    group = [-1] * n
    out = []
    for i in np.argsort(-length, kind="stable").tolist():
        if group[i] >= 0:
            continue
        group[i] = len(out)
        t_lo, t_hi = 0.0, float(length[i])
        for j, lo, hi in candidates[i]:  # the near pieces in index order, the span growing
            if group[j] >= 0:
                continue
            if lo > t_hi + gap_px or hi < t_lo - gap_px:
                continue
            t_lo, t_hi = min(t_lo, lo), max(t_hi, hi)
            group[j] = group[i]
        out.append((i, t_lo, t_hi))
    idx, lo_hi = np.array([o[0] for o in out]), np.array([o[1:] for o in out])
    merged = np.concatenate([p0[idx] + lo_hi[:, :1] * d[idx], p0[idx] + lo_hi[:, 1:] * d[idx]],
                            axis=1)
    return merged, np.asarray(group)
