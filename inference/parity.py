"""Counting how many outputs of one model version another reproduces: the export's parity
reports and the int8 self-check (boxes and segments in the same pixels, matched one-to-one)."""

from __future__ import annotations

import numpy as np


def box_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(n, m) IoU of two sets of ``x0 y0 x1 y1`` boxes."""
    a, b = np.asarray(a, np.float64).reshape(-1, 4), np.asarray(b, np.float64).reshape(-1, 4)
    lt = np.maximum(a[:, None, :2], b[None, :, :2])
    rb = np.minimum(a[:, None, 2:], b[None, :, 2:])
    inter = np.prod((rb - lt).clip(0), axis=2)
    area_a = np.prod((a[:, 2:] - a[:, :2]).clip(0), axis=1)
    area_b = np.prod((b[:, 2:] - b[:, :2]).clip(0), axis=1)
    return inter / np.maximum(area_a[:, None] + area_b[None] - inter, 1e-12)


def match_boxes(a_xyxy: np.ndarray, a_cls: np.ndarray, b_xyxy: np.ndarray, b_cls: np.ndarray,
                iou: float = 0.5) -> int:
    """Boxes of ``a`` matched one-to-one by a box of ``b`` of the same class with IoU >= iou."""
    if len(a_xyxy) == 0 or len(b_xyxy) == 0:
        return 0
    m = box_iou(a_xyxy, b_xyxy)
    m[np.asarray(a_cls)[:, None] != np.asarray(b_cls)[None, :]] = 0
    return _greedy(m, iou, larger_is_better=True)


def match_segments(a: np.ndarray, b: np.ndarray, tol_px: float = 2.0) -> int:
    """Segments (x0, y0, x1, y1) of ``a`` matched one-to-one by a segment of ``b`` whose end
    points are within ``tol_px`` (either direction)."""
    if len(a) == 0 or len(b) == 0:
        return 0
    a, b = np.asarray(a, float), np.asarray(b, float)
    fwd = np.maximum(np.linalg.norm(a[:, None, :2] - b[None, :, :2], axis=2),
                     np.linalg.norm(a[:, None, 2:] - b[None, :, 2:], axis=2))
    rev = np.maximum(np.linalg.norm(a[:, None, :2] - b[None, :, 2:], axis=2),
                     np.linalg.norm(a[:, None, 2:] - b[None, :, :2], axis=2))
    return _greedy(np.minimum(fwd, rev), tol_px, larger_is_better=False)


def _greedy(score: np.ndarray, threshold: float, larger_is_better: bool) -> int:
    order = np.argsort(-score if larger_is_better else score, axis=None)
    used_a, used_b, n = set(), set(), 0
    for flat in order:
        i, j = np.unravel_index(flat, score.shape)
        v = score[i, j]
        if (v < threshold) if larger_is_better else (v > threshold):
            break
        if i in used_a or j in used_b:
            continue
        used_a.add(i)
        used_b.add(j)
        n += 1
    return n


def line_coverage(a: np.ndarray, b: np.ndarray, tol_px: float = 2.0, max_angle_deg: float = 5.0,
                  step_px: float = 4.0) -> tuple[int, int]:
    """How much of segments ``a`` (x0, y0, x1, y1) lies on segments of ``b``: points every
    ``step_px`` along each segment of ``a`` (at least 2 per segment), and how many of them are
    within ``tol_px`` of a segment of ``b`` whose direction is within ``max_angle_deg``.
    Returns (points, covered). Unlike end-point matching, a line that ``b`` found split in
    two, or a pixel longer, still counts as found."""
    a = np.asarray(a, np.float64).reshape(-1, 4)
    b = np.asarray(b, np.float64).reshape(-1, 4)
    if len(a) == 0:
        return 0, 0
    d_a = a[:, 2:] - a[:, :2]
    n = np.maximum(np.ceil(np.hypot(d_a[:, 0], d_a[:, 1]) / step_px).astype(int) + 1, 2)
    owner = np.repeat(np.arange(len(a)), n)
    t = np.concatenate([np.linspace(0.0, 1.0, k) for k in n])
    pts = a[owner, :2] + t[:, None] * d_a[owner]
    if len(b) == 0:
        return len(pts), 0
    d_b = b[:, 2:] - b[:, :2]
    len2 = np.maximum((d_b ** 2).sum(axis=1), 1e-12)
    ang_a, ang_b = np.arctan2(d_a[:, 1], d_a[:, 0]), np.arctan2(d_b[:, 1], d_b[:, 0])
    diff = np.abs((ang_a[:, None] - ang_b[None, :] + np.pi / 2) % np.pi - np.pi / 2)
    # Distances only to the segments of b parallel to each point's own segment and whose boxes,
    # widened by the tolerance, meet its box: a self-check compares thousands of points with
    # hundreds of segments, few of them near each other.
    lo_a, hi_a = np.minimum(a[:, :2], a[:, 2:]), np.maximum(a[:, :2], a[:, 2:])
    lo_b, hi_b = np.minimum(b[:, :2], b[:, 2:]) - tol_px, np.maximum(b[:, :2], b[:, 2:]) + tol_px
    meet = ((lo_a[:, None] <= hi_b[None]) & (lo_b[None] <= hi_a[:, None])).all(axis=2)
    p_idx, j = np.nonzero(((diff <= np.radians(max_angle_deg)) & meet)[owner])
    rel = pts[p_idx] - b[j, :2]
    s = np.clip((rel * d_b[j]).sum(axis=1) / len2[j], 0.0, 1.0)
    near = np.hypot(*(rel - s[:, None] * d_b[j]).T) <= tol_px
    covered = np.zeros(len(pts), dtype=bool)
    covered[p_idx[near]] = True
    return len(pts), int(covered.sum())
