"""Validation of a detector on a YOLO dataset split: mAP, P/R/F1, curves, time per image.

The images go through the same letterbox and NMS as the runtime (:mod:`stairloc.inference.
detector`), at confidence 0.001 and IoU 0.6 for the mAP; metrics are computed in each image's
own pixels.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from stairloc.data.loader import EvalDataset, collate_eval
from stairloc.data.yolo_dataset import LabeledImage
from stairloc.inference.detector import postprocess
from stairloc.training.metrics import DetectionStats
from stairloc.training.yolo_model import YoloV5

log = logging.getLogger(__name__)


def _input_targets(metas, img_size: int) -> torch.Tensor:
    """The batch's boxes as the loss takes them: (n, 6) image index, class, cx, cy, w, h
    normalised to the letterboxed input."""
    rows = []
    for k, (boxes, _, lb, _) in enumerate(metas):
        b = torch.as_tensor(np.asarray(boxes, dtype=np.float64)).reshape(-1, 5)
        x0 = b[:, 1] * lb.scale + lb.pad_left
        y0 = b[:, 2] * lb.scale + lb.pad_top
        x1 = b[:, 3] * lb.scale + lb.pad_left
        y1 = b[:, 4] * lb.scale + lb.pad_top
        rows.append(torch.stack([torch.full_like(x0, k), b[:, 0], (x0 + x1) / 2 / img_size,
                                 (y0 + y1) / 2 / img_size, (x1 - x0) / img_size,
                                 (y1 - y0) / img_size], 1))
    return torch.cat(rows).float() if rows else torch.zeros((0, 6))


@torch.no_grad()
def evaluate(model: YoloV5, items: list[LabeledImage], img_size: int, device: torch.device,
             batch_size: int = 16, conf: float = 0.001, iou: float = 0.6,
             workers: int = 0, progress: bool = False, loss_fn=None,
             protocol: str = "stairloc") -> dict:
    """Metrics of ``model`` on ``items`` (see :class:`DetectionStats.compute`) plus
    ``ms_per_image`` (network + NMS, on ``device``); with ``loss_fn`` (the trainer's
    :class:`~stairloc.training.yolo_loss.YoloLoss`) also the validation losses ``val_box_loss``,
    ``val_obj_loss``, ``val_cls_loss`` (per image, on the letterboxed, unaugmented images).
    ``protocol="yolov5"``: multi-label NMS, matching and AP as YOLOv5's val.py
    (:mod:`stairloc.training.metrics`)."""
    was_training = model.training
    model.eval()
    loader = torch.utils.data.DataLoader(EvalDataset(items, img_size), batch_size=batch_size,
                                         shuffle=False, num_workers=workers,
                                         collate_fn=collate_eval)
    stats = DetectionStats(model.nc, protocol)
    seconds, n_images = 0.0, 0
    loss_sum = torch.zeros(3, dtype=torch.float64)
    for images, metas in tqdm(loader, desc="val", unit="batch", disable=not progress,
                              leave=False):
        t0 = time.perf_counter()
        x = images.to(device, non_blocking=True).float() / 255.0
        if loss_fn is not None:
            decoded, levels = model.forward_with_raw(x)
            _, parts = loss_fn([p.float() for p in levels],
                               _input_targets(metas, img_size).to(device), img_size)
            loss_sum += parts.detach().double().cpu() * len(images)
        else:
            decoded = model(x)
        raw = decoded.float().cpu().numpy()
        dets = [postprocess(r, conf, iou, multi_label=protocol == "yolov5") for r in raw]
        seconds += time.perf_counter() - t0
        n_images += len(images)
        for det, (boxes, _, lb, (w, h)) in zip(dets, metas, strict=True):
            xyxy = lb.to_image(det.xyxy, w, h)
            stats.add(xyxy, det.conf, det.cls, boxes[:, 1:5], boxes[:, 0])
    model.train(was_training)
    out = stats.compute()
    out["ms_per_image"] = 1000.0 * seconds / max(n_images, 1)
    out["images"] = n_images
    if loss_fn is not None:
        box, obj, cls = (loss_sum / max(n_images, 1)).tolist()
        out.update(val_box_loss=box, val_obj_loss=obj, val_cls_loss=cls)
    return out


def plot_results(metrics: dict, names: list[str], out_dir: str | Path) -> list[Path]:
    """PR curves and the confusion matrix as PNG images (matplotlib, written atomically)."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from stairloc.inference.common.atomic import write_bytes_atomic

    out_dir = Path(out_dir)
    written = []
    fig, ax = plt.subplots(figsize=(6, 5))
    for c, (prec, rec) in enumerate(metrics["_pr_curves"]):
        if len(prec):
            env = np.maximum.accumulate(prec[::-1])[::-1]
            ax.plot(rec, env, label=f"{names[c]} AP50 {metrics['per_class'][c]['ap50']:.3f}")
    ax.set(xlabel="recall", ylabel="precision", xlim=(0, 1), ylim=(0, 1.02),
           title=f"PR (IoU 0.5), mAP@0.5 {metrics['map50']:.3f}")
    ax.legend(loc="lower left")
    written.append(_save(fig, out_dir / "pr_curve.png", io, plt, write_bytes_atomic))
    cm = np.asarray(metrics["confusion"], dtype=float)
    fig, ax = plt.subplots(figsize=(5, 4.5))
    ax.imshow(cm, cmap="Blues")
    labels = [*names, "background"]
    ax.set_xticks(range(len(labels)), labels, rotation=45, ha="right")
    ax.set_yticks(range(len(labels)), labels)
    for i in range(cm.shape[0]):
        for j in range(cm.shape[1]):
            ax.text(j, i, f"{int(cm[i, j])}", ha="center", va="center")
    ax.set(xlabel="true", ylabel="predicted", title="confusion (conf 0.25, IoU 0.45)")
    fig.tight_layout()
    written.append(_save(fig, out_dir / "confusion_matrix.png", io, plt, write_bytes_atomic))
    return written


def _save(fig, path, io, plt, write_bytes_atomic) -> Path:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    write_bytes_atomic(path, buf.getvalue())
    return path
