"""AutoAnchor: check the anchors against the training boxes, and find better ones when they fit
them badly (numpy only).

A box fits an anchor when neither side differs from the anchor's by more than ``anchor_t``
(the loss's matching rule, :mod:`stairloc.training.yolo_loss`). The *best possible recall* is
the share of training boxes that fit at least one anchor: a box that fits none is never
assigned and never learnt. Below :data:`MIN_RECALL` new anchors are made: k-means on the boxes'
sizes, then a few hundred rounds of random mutation that keep a change only when it raises the
fitness (the mean, over boxes, of their best anchor's ratio where it fits). The same recipe as
YOLOv5's AutoAnchor; the sizes are in pixels at the training input size.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence

import numpy as np

log = logging.getLogger(__name__)

#: YOLOv5's threshold: new anchors are sought below this best possible recall.
MIN_RECALL = 0.98


def label_sizes(items: Sequence, img_size: int) -> np.ndarray:
    """(n, 2) widths and heights in pixels of every box of ``items`` (each with ``size`` (w, h)
    and ``boxes`` (k, 5) ``class cx cy w h`` normalised), its image resized so that the longer
    side is ``img_size`` (as the training loader does)."""
    out = []
    for item in items:
        w, h = item.size
        scale = img_size / max(w, h)
        b = np.asarray(item.boxes, dtype=np.float64).reshape(-1, 5)
        out.append(b[:, 3:5] * np.array([w * scale, h * scale]))
    return np.concatenate(out) if out else np.zeros((0, 2))


def _ratios(wh: np.ndarray, anchors: np.ndarray) -> np.ndarray:
    """(n, k): per box and anchor the smaller of min(w/a_w, a_w/w) and the same for h."""
    r = wh[:, None, :] / anchors[None, :, :]
    return np.minimum(r, 1.0 / r).min(axis=2)


def best_possible_recall(wh: np.ndarray, anchors: np.ndarray, anchor_t: float
                         ) -> tuple[float, float]:
    """Share of the boxes (n, 2) that fit at least one of the anchors (k, 2) within
    ``anchor_t``, and how many anchors a box fits on average."""
    if len(wh) == 0:
        return 1.0, 0.0
    x = _ratios(wh, anchors)
    fits = x > 1.0 / anchor_t
    return float(fits.any(axis=1).mean()), float(fits.sum(axis=1).mean())


def _fitness(wh: np.ndarray, anchors: np.ndarray, anchor_t: float) -> float:
    best = _ratios(wh, anchors).max(axis=1)
    return float(np.mean(best * (best > 1.0 / anchor_t)))


def _kmeans(x: np.ndarray, k: int, rng: np.random.Generator, rounds: int = 50) -> np.ndarray:
    """Lloyd's k-means (k-means++ seeding) of the rows of ``x``; the k centres."""
    centres = [x[rng.integers(len(x))]]
    for _ in range(1, k):
        d2 = np.min(((x[:, None, :] - np.array(centres)[None]) ** 2).sum(-1), axis=1)
        centres.append(x[rng.choice(len(x), p=d2 / d2.sum())] if d2.sum() > 0
                       else x[rng.integers(len(x))])
    c = np.array(centres)
    for _ in range(rounds):
        label = ((x[:, None, :] - c[None]) ** 2).sum(-1).argmin(axis=1)
        new = np.array([x[label == j].mean(axis=0) if np.any(label == j) else c[j]
                        for j in range(k)])
        if np.allclose(new, c):
            break
        c = new
    return c


def evolve_anchors(wh: np.ndarray, n: int, anchor_t: float, generations: int = 1000,
                   seed: int = 0) -> np.ndarray:
    """``n`` anchors (n, 2) in pixels, sorted by area, for the box sizes ``wh`` (n, 2): k-means
    on the sizes (each axis scaled by its spread), then mutation (each anchor's sides scaled by
    up to about +-10 %, kept when the fitness rises)."""
    rng = np.random.default_rng(seed)
    wh = wh[(wh >= 2.0).all(axis=1)]
    if len(wh) < n:
        raise ValueError(f"{len(wh)} boxes of at least 2 px: too few for {n} anchors")
    spread = wh.std(axis=0)
    spread[spread == 0] = 1.0
    k = _kmeans(wh / spread, n, rng) * spread
    best = _fitness(wh, k, anchor_t)
    for _ in range(generations):
        v = np.ones_like(k)
        while (v == 1).all():
            v = ((rng.random(k.shape) < 0.9) * rng.random() * rng.standard_normal(k.shape)
                 * 0.1 + 1).clip(0.3, 3.0)
        trial = (k * v).clip(min=2.0)
        f = _fitness(wh, trial, anchor_t)
        if f > best:
            best, k = f, trial
    return k[np.argsort(k.prod(axis=1))]


def check_anchors(anchors_px: np.ndarray, wh: np.ndarray, anchor_t: float, seed: int = 0
                  ) -> tuple[np.ndarray | None, dict]:
    """New anchors (same shape as ``anchors_px``, (nl, na, 2) pixels, small to large over the
    levels) when the best possible recall of ``anchors_px`` on the boxes ``wh`` is below
    :data:`MIN_RECALL` and the new ones do better, else None; and the record
    (``recall_before``, ``anchors_per_box_before``, and ``recall_after``, ``anchors_px`` when
    replaced)."""
    flat = np.asarray(anchors_px, dtype=np.float64).reshape(-1, 2)
    bpr, aat = best_possible_recall(wh, flat, anchor_t)
    record = {"boxes": int(len(wh)), "anchor_t": anchor_t, "recall_before": bpr,
              "anchors_per_box_before": aat, "replaced": False}
    if bpr >= MIN_RECALL or len(wh) < len(flat):
        return None, record
    new = evolve_anchors(wh, len(flat), anchor_t, seed=seed)
    bpr_new, aat_new = best_possible_recall(wh, new, anchor_t)
    record.update(recall_after=bpr_new, anchors_per_box_after=aat_new)
    if bpr_new <= bpr:
        return None, record
    record.update(replaced=True, anchors_px=new.reshape(np.shape(anchors_px)).tolist())
    return new.reshape(np.shape(anchors_px)), record
