"""YOLOv5's detection loss: target assignment, CIoU box loss, BCE objectness and class losses.

Assignment (per output level): a target matches each anchor whose width and height ratios to it
are within ``anchor_t``; it is assigned to its own cell and the two neighbouring cells nearest to
its centre. With ``assign_unmatched``, a target no anchor of any level matches gets the one
closest anchor (smallest worst ratio) instead of none. Box loss ``1 - CIoU`` over matched
predictions, objectness BCE against the (detached) IoU, class BCE, balanced over levels
(4, 1, 0.4) and scaled as YOLOv5 does for image size, class count and level count.

Normalisers (matched predictions per level, batch size) are sums over every process of a
distributed run, so that the gradients DDP averages equal those of one process on the whole
batch.
"""

from __future__ import annotations

import math

import torch
import torch.distributed as dist
from torch import nn

from stairloc.training.train_config import LossConfig
from stairloc.training.yolo_model import YoloV5

_BALANCE = (4.0, 1.0, 0.4)
#: Neighbour cell offsets: own cell, left, up, right, down (times 0.5 of a cell).
_OFFSETS = torch.tensor([[0, 0], [1, 0], [0, 1], [-1, 0], [0, -1]], dtype=torch.float32) * 0.5


def bbox_ciou(b1: torch.Tensor, b2: torch.Tensor, eps: float = 1e-7) -> torch.Tensor:
    """Complete IoU (Zheng et al. 2020) of (n, 4) ``cx cy w h`` boxes, element-wise."""
    (x1, y1, w1, h1), (x2, y2, w2, h2) = b1.unbind(-1), b2.unbind(-1)
    b1x0, b1x1, b1y0, b1y1 = x1 - w1 / 2, x1 + w1 / 2, y1 - h1 / 2, y1 + h1 / 2
    b2x0, b2x1, b2y0, b2y1 = x2 - w2 / 2, x2 + w2 / 2, y2 - h2 / 2, y2 + h2 / 2
    inter = ((torch.min(b1x1, b2x1) - torch.max(b1x0, b2x0)).clamp(0)
             * (torch.min(b1y1, b2y1) - torch.max(b1y0, b2y0)).clamp(0))
    union = w1 * h1 + w2 * h2 - inter + eps
    iou = inter / union
    cw = torch.max(b1x1, b2x1) - torch.min(b1x0, b2x0)
    ch = torch.max(b1y1, b2y1) - torch.min(b1y0, b2y0)
    c2 = cw ** 2 + ch ** 2 + eps
    rho2 = (x2 - x1) ** 2 + (y2 - y1) ** 2
    v = (4 / math.pi ** 2) * (torch.atan(w2 / (h2 + eps)) - torch.atan(w1 / (h1 + eps))) ** 2
    with torch.no_grad():
        alpha = v / (v - iou + (1 + eps))
    return iou - (rho2 / c2 + v * alpha)


def _worst_ratio(wh: torch.Tensor, anchors: torch.Tensor) -> torch.Tensor:
    """(na, nt): for each anchor (na, 2) and target size (nt, 2), the larger of the w and h
    ratios either way (1 = the same size); a match needs it below ``anchor_t``."""
    r = wh.unsqueeze(0) / anchors.view(-1, 1, 2)
    return torch.max(r, 1 / r).max(-1).values


def _global_sum(x: float, device) -> float:
    if dist.is_available() and dist.is_initialized():
        t = torch.tensor([x], dtype=torch.float64, device=device)
        dist.all_reduce(t)
        return float(t.item())
    return x


def _world() -> int:
    return dist.get_world_size() if dist.is_available() and dist.is_initialized() else 1


class YoloLoss:
    """Callable: (raw level outputs, targets (n, 6) image cls cx cy w h normalised, image size)
    -> (total loss scaled by the batch, detached (box, obj, cls) components)."""

    def __init__(self, model: YoloV5, cfg: LossConfig) -> None:
        head = model.detect
        self.na, self.nc, self.nl = head.na, head.nc, head.nl
        self.anchors = head.anchors  # (nl, na, 2), stride units
        self.cfg = cfg
        self.balance = _BALANCE if self.nl == 3 else (4.0, 1.0, 0.25, 0.06, 0.02)[: self.nl]
        self.bce = nn.BCEWithLogitsLoss(reduction="sum")
        self.cp, self.cn = 1.0 - 0.5 * cfg.label_smoothing, 0.5 * cfg.label_smoothing

    def __call__(self, preds: list[torch.Tensor], targets: torch.Tensor, img_size: int
                 ) -> tuple[torch.Tensor, torch.Tensor]:
        device = preds[0].device
        cfg, world = self.cfg, _world()
        gain_box = cfg.box * 3 / self.nl
        gain_cls = cfg.cls * self.nc / 80 * 3 / self.nl
        gain_obj = cfg.obj * (img_size / 640) ** 2 * 3 / self.nl
        lbox = torch.zeros((), device=device)
        lobj = torch.zeros((), device=device)
        lcls = torch.zeros((), device=device)
        batch = preds[0].shape[0]
        global_batch = _global_sum(float(batch), device)
        forced = self._closest_anchors(preds, targets) if cfg.assign_unmatched else None
        for i, p in enumerate(preds):
            b, a, gj, gi, tbox, tcls, anchors = self._assign(
                p, targets, i, None if forced is None else forced[i])
            tobj = torch.zeros(p.shape[:4], device=device, dtype=p.dtype)
            n = len(b)
            n_global = _global_sum(float(n), device)
            if n:
                ps = p[b, a, gj, gi]
                pxy = ps[:, :2].sigmoid() * 2 - 0.5
                pwh = (ps[:, 2:4].sigmoid() * 2) ** 2 * anchors
                iou = bbox_ciou(torch.cat((pxy, pwh), 1), tbox)
                # Mean over every process's matches: local sum * world / global count.
                lbox = lbox + (1.0 - iou).sum() * world / n_global
                score = iou.detach().clamp(0).to(tobj.dtype)
                order = score.argsort()  # a cell matched twice keeps its best IoU
                tobj[b[order], a[order], gj[order], gi[order]] = score[order]
                if self.nc > 1:
                    t = torch.full_like(ps[:, 5:], self.cn)
                    t[torch.arange(n, device=device), tcls] = self.cp
                    lcls = lcls + self.bce(ps[:, 5:], t) * world / (n_global * self.nc)
            lobj = lobj + self.bce(p[..., 4], tobj) * world / (global_batch / batch *
                                                                 tobj.numel()) \
                * self.balance[i]
        lbox, lobj, lcls = lbox * gain_box, lobj * gain_obj, lcls * gain_cls
        total = (lbox + lobj + lcls) * global_batch
        return total, torch.stack((lbox, lobj, lcls)).detach()

    def _closest_anchors(self, preds: list[torch.Tensor], targets: torch.Tensor
                         ) -> list[torch.Tensor]:
        """Per level, for each target the anchor it is given there although no anchor matches
        it within ``anchor_t`` (its closest over all levels), else -1."""
        device = preds[0].device
        nt = len(targets)
        out = [torch.full((nt,), -1, dtype=torch.long, device=device) for _ in preds]
        if nt == 0:
            return out
        worst = []
        for level, p in enumerate(preds):
            ny, nx = p.shape[2:4]
            wh = targets[:, 4:6].to(device) * torch.tensor([nx, ny], device=device,
                                                           dtype=targets.dtype)
            worst.append(_worst_ratio(wh, self.anchors[level].to(device)))
        best, idx = torch.stack(worst).flatten(0, 1).min(0)                     # over nl * na
        unmatched = best >= self.cfg.anchor_t
        for level in range(len(preds)):
            here = unmatched & (idx // self.na == level)
            out[level][here] = idx[here] % self.na
        return out

    def _assign(self, p: torch.Tensor, targets: torch.Tensor, level: int,
                forced: torch.Tensor | None = None):
        """Matched (image, anchor, row, column), target boxes relative to their cell, classes,
        and the matched anchors (grid units), for one output level. ``forced``: (nt,) an anchor
        each target also matches (-1: none)."""
        device = p.device
        _, na, ny, nx, _ = p.shape
        anchors = self.anchors[level].to(device)
        nt = len(targets)
        empty = torch.zeros(0, dtype=torch.long, device=device)
        if nt == 0:
            return empty, empty, empty, empty, torch.zeros(0, 4, device=device), empty, \
                torch.zeros(0, 2, device=device)
        gain = torch.tensor([1, 1, nx, ny, nx, ny], device=device, dtype=targets.dtype)
        t = targets.to(device) * gain                                   # (nt, 6) grid units
        t = t.unsqueeze(0).expand(na, nt, 6)                             # per anchor
        ai = torch.arange(na, device=device).view(na, 1).expand(na, nt)
        ok = _worst_ratio(t[0, :, 4:6], anchors) < self.cfg.anchor_t
        if forced is not None:
            ok = ok | (ai == forced.view(1, nt))
        t, ai = t[ok], ai[ok]                                            # (m, 6), (m,)
        gxy = t[:, 2:4]
        gxi = torch.tensor([nx, ny], device=device, dtype=t.dtype) - gxy
        j, k = ((gxy % 1 < 0.5) & (gxy > 1)).T
        l_, m = ((gxi % 1 < 0.5) & (gxi > 1)).T
        use = torch.stack((torch.ones_like(j), j, k, l_, m))              # (5, m)
        t = t.unsqueeze(0).expand(5, -1, -1)[use]
        ai = ai.unsqueeze(0).expand(5, -1)[use]
        offsets = (torch.zeros_like(gxy).unsqueeze(0) + _OFFSETS.to(device).view(5, 1, 2))[use]
        b, c = t[:, 0].long(), t[:, 1].long()
        gxy, gwh = t[:, 2:4], t[:, 4:6]
        gij = (gxy - offsets).long()
        gi, gj = gij[:, 0].clamp(0, nx - 1), gij[:, 1].clamp(0, ny - 1)
        tbox = torch.cat((gxy - torch.stack((gi, gj), 1), gwh), 1)
        return b, ai, gj, gi, tbox, c, anchors[ai]
