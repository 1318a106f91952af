"""Counting how many outputs of one model version another reproduces (for parity reports)."""

from __future__ import annotations

import numpy as np

from stairloc.training.metrics import box_iou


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
