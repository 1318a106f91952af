"""Detection metrics: COCO-style mAP@0.5 and mAP@0.5:0.95, P/R/F1, confusion matrix (numpy).

Matching (per image, per IoU threshold): predictions in descending confidence each take the
unmatched ground-truth box of their class with the highest IoU at or above the threshold.
AP is the area under the precision envelope sampled at 101 recall points (0, 0.01, ..., 1), as
the COCO evaluation does; mAP@0.5:0.95 averages the thresholds 0.50, 0.55, ..., 0.95.
Boxes are (n, 4) ``x0 y0 x1 y1`` in one image's pixels.

``protocol="yolov5"`` scores as YOLOv5's ``val.py`` does instead (for comparing with numbers it
printed): prediction/ground-truth pairs are matched in descending IoU rather than confidence,
and AP is the trapezoidal area under the envelope interpolated linearly at the 101 recall
points, with (recall 0, precision 1) and (recall 1, precision 0) added at the ends.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from stairloc.inference.parity import box_iou

IOU_THRESHOLDS = np.linspace(0.5, 0.95, 10)
RECALL_POINTS = np.linspace(0.0, 1.0, 101)


PROTOCOLS = ("stairloc", "yolov5")


def match_image(pred_xyxy: np.ndarray, pred_conf: np.ndarray, pred_cls: np.ndarray,
                gt_xyxy: np.ndarray, gt_cls: np.ndarray, protocol: str = "stairloc"
                ) -> np.ndarray:
    """(n_pred, 10) bool: prediction k is a true positive at IoU threshold t."""
    n = len(pred_xyxy)
    tp = np.zeros((n, len(IOU_THRESHOLDS)), dtype=bool)
    if n == 0 or len(gt_xyxy) == 0:
        return tp
    iou = box_iou(pred_xyxy, gt_xyxy)
    iou[np.asarray(pred_cls)[:, None] != np.asarray(gt_cls)[None, :]] = 0.0
    if protocol == "yolov5":
        return _match_by_iou(iou, tp)
    order = np.argsort(-np.asarray(pred_conf), kind="stable")
    for t, thr in enumerate(IOU_THRESHOLDS):
        taken = np.zeros(len(gt_xyxy), dtype=bool)
        for k in order:
            cand = np.where(~taken & (iou[k] >= thr))[0]
            if len(cand):
                g = cand[np.argmax(iou[k, cand])]
                taken[g] = True
                tp[k, t] = True
    return tp


def _match_by_iou(iou: np.ndarray, tp: np.ndarray) -> np.ndarray:
    """YOLOv5's matching: per threshold, each prediction keeps its best ground-truth box at or
    above it; then each ground-truth box its first prediction in the input order (the NMS
    output, descending confidence)."""
    for t, thr in enumerate(IOU_THRESHOLDS):
        k, g = np.nonzero(iou >= thr)
        if not len(k):
            continue
        order = np.argsort(-iou[k, g], kind="stable")
        k, g = k[order], g[order]
        _, first = np.unique(k, return_index=True)      # result in prediction order
        k, g = k[first], g[first]
        _, first = np.unique(g, return_index=True)
        tp[k[first], t] = True
    return tp


def _ap_yolov5(recall: np.ndarray, precision: np.ndarray) -> float:
    mrec = np.concatenate(([0.0], recall, [1.0]))
    mpre = np.concatenate(([1.0], precision, [0.0]))
    mpre = np.flip(np.maximum.accumulate(np.flip(mpre)))
    x = np.linspace(0.0, 1.0, 101)
    y = np.interp(x, mrec, mpre)
    return float(np.sum((y[1:] + y[:-1]) / 2 * np.diff(x)))


def average_precision(tp: np.ndarray, conf: np.ndarray, n_gt: int, protocol: str = "stairloc"
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """AP per IoU threshold (10,) of one class, and its precision and recall curves at the
    threshold 0.5 in descending confidence."""
    if n_gt == 0 or len(tp) == 0:
        return np.zeros(len(IOU_THRESHOLDS)), np.zeros(0), np.zeros(0)
    order = np.argsort(-conf, kind="stable")
    tp = tp[order]
    ctp = np.cumsum(tp, axis=0)
    cfp = np.cumsum(~tp, axis=0)
    recall = ctp / n_gt
    precision = ctp / np.maximum(ctp + cfp, 1e-12)
    ap = np.zeros(tp.shape[1])
    for t in range(tp.shape[1]):
        if protocol == "yolov5":
            ap[t] = _ap_yolov5(recall[:, t], precision[:, t])
            continue
        envelope = np.maximum.accumulate(precision[::-1, t])[::-1]
        idx = np.searchsorted(recall[:, t], RECALL_POINTS, side="left")
        ok = idx < len(envelope)
        ap[t] = np.where(ok, envelope[np.minimum(idx, len(envelope) - 1)], 0.0).mean()
    return ap, precision[:, 0], recall[:, 0]


@dataclass
class DetectionStats:
    """Accumulates predictions and ground truth of many images; :meth:`compute` gives metrics."""

    nc: int
    protocol: str = "stairloc"
    tp: list[np.ndarray] = field(default_factory=list)
    conf: list[np.ndarray] = field(default_factory=list)
    pred_cls: list[np.ndarray] = field(default_factory=list)
    gt_cls: list[np.ndarray] = field(default_factory=list)
    confusion: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.confusion = np.zeros((self.nc + 1, self.nc + 1), dtype=np.int64)

    def add(self, pred_xyxy, pred_conf, pred_cls, gt_xyxy, gt_cls,
            conf_cm: float = 0.25, iou_cm: float = 0.45) -> None:
        pred_conf, pred_cls = np.asarray(pred_conf), np.asarray(pred_cls).astype(int)
        gt_cls = np.asarray(gt_cls).astype(int)
        self.tp.append(match_image(pred_xyxy, pred_conf, pred_cls, gt_xyxy, gt_cls,
                                   self.protocol))
        self.conf.append(pred_conf)
        self.pred_cls.append(pred_cls)
        self.gt_cls.append(gt_cls)
        self._confusion(np.asarray(pred_xyxy).reshape(-1, 4), pred_conf, pred_cls,
                        np.asarray(gt_xyxy).reshape(-1, 4), gt_cls, conf_cm, iou_cm)

    def _confusion(self, pxy, pconf, pcls, gxy, gcls, conf_cm, iou_cm) -> None:
        """Rows: predicted class (last = background), columns: true class (last = background)."""
        keep = pconf >= conf_cm
        pxy, pcls = pxy[keep], pcls[keep]
        bg = self.nc
        iou = box_iou(pxy, gxy)
        used_p, used_g = set(), set()
        for flat in np.argsort(-iou, axis=None):
            k, g = np.unravel_index(flat, iou.shape)
            if iou[k, g] < iou_cm:
                break
            if k in used_p or g in used_g:
                continue
            used_p.add(k)
            used_g.add(g)
            self.confusion[pcls[k], gcls[g]] += 1
        for k in range(len(pxy)):
            if k not in used_p:
                self.confusion[pcls[k], bg] += 1
        for g in range(len(gxy)):
            if g not in used_g:
                self.confusion[bg, gcls[g]] += 1

    def compute(self) -> dict:
        """``map50``, ``map50_95``, and per class AP, P, R, F1 at the best mean-F1 confidence."""
        tp = np.concatenate(self.tp) if self.tp else np.zeros((0, 10), bool)
        conf = np.concatenate(self.conf) if self.conf else np.zeros(0)
        pcls = np.concatenate(self.pred_cls) if self.pred_cls else np.zeros(0, int)
        gcls = np.concatenate(self.gt_cls) if self.gt_cls else np.zeros(0, int)
        grid = np.linspace(0, 1, 1001)
        ap = np.zeros((self.nc, 10))
        p_curve = np.zeros((self.nc, len(grid)))
        r_curve = np.zeros((self.nc, len(grid)))
        pr_curves = []
        n_gt = np.bincount(gcls, minlength=self.nc)[: self.nc]
        for c in range(self.nc):
            sel = pcls == c
            ap[c], prec, rec = average_precision(tp[sel], conf[sel], int(n_gt[c]),
                                                 self.protocol)
            pr_curves.append((prec, rec))
            if sel.any() and n_gt[c]:
                order = np.argsort(-conf[sel], kind="stable")
                cs = conf[sel][order]
                ctp = np.cumsum(tp[sel][order, 0])
                npred = np.arange(1, len(cs) + 1)
                # At confidence threshold x: predictions with conf >= x.
                count = np.searchsorted(-cs, -grid, side="right")
                ok = count > 0
                last = np.maximum(count - 1, 0)
                p_curve[c] = np.where(ok, ctp[last] / npred[last], 1.0)
                r_curve[c] = np.where(ok, ctp[last] / n_gt[c], 0.0)
        f1 = 2 * p_curve * r_curve / np.maximum(p_curve + r_curve, 1e-12)
        present = n_gt > 0
        mean_f1 = f1[present].mean(0) if present.any() else np.zeros(len(grid))
        best = int(np.argmax(mean_f1))
        per_class = []
        for c in range(self.nc):
            per_class.append({"class": c, "instances": int(n_gt[c]),
                              "ap50": float(ap[c, 0]), "ap50_95": float(ap[c].mean()),
                              "precision": float(p_curve[c, best]) if n_gt[c] else 0.0,
                              "recall": float(r_curve[c, best]), "f1": float(f1[c, best])})
        return {"map50": float(ap[present, 0].mean()) if present.any() else 0.0,
                "map50_95": float(ap[present].mean()) if present.any() else 0.0,
                "precision": float(p_curve[present, best].mean()) if present.any() else 0.0,
                "recall": float(r_curve[present, best].mean()) if present.any() else 0.0,
                "f1": float(mean_f1[best]), "best_conf": float(grid[best]),
                "per_class": per_class, "confusion": self.confusion.tolist(),
                "_pr_curves": pr_curves}


def public_metrics(metrics: dict, names: list[str]) -> dict:
    """The JSON-ready part of the metrics, class names attached."""
    out = {k: v for k, v in metrics.items() if not k.startswith("_")}
    out["per_class"] = [{**pc, "name": names[pc["class"]]} for pc in metrics["per_class"]]
    return out
