"""``stairloc val``: a checkpoint's COCO-style metrics on one split of a YOLO dataset."""

from __future__ import annotations

import logging
from pathlib import Path

import torch

from stairloc.data.yolo_dataset import check_split, load_data_yaml
from stairloc.inference.common.atomic import write_json_atomic
from stairloc.inference.common.errors import InputError
from stairloc.training.checkpoint import load_detector
from stairloc.training.evaluate import evaluate, plot_results, public_metrics

log = logging.getLogger(__name__)


def validate_checkpoint(data: str | Path, weights: str | Path, split: str = "val",
                        img: int | None = None, device: str = "cpu", batch: int = 16,
                        plots: str | Path | None = None, protocol: str = "stairloc") -> dict:
    """Metrics (``map50``, ``map50_95``, ``per_class``, ``ms_per_image``...) of ``weights``;
    ``protocol``: see :mod:`stairloc.training.metrics`."""
    spec = load_data_yaml(data)
    model, info = load_detector(weights)
    if model.nc != spec.nc:
        raise InputError(f"{weights}: has {model.nc} classes, {data} {spec.nc}")
    items, report = check_split(spec, split)
    for line in report.lines():
        log.warning("%s %s: %s", spec.yaml_path, split, line)
    size = int(img or info.get("img") or 640)
    if size % 32:
        raise InputError(f"--img {size}: expected a multiple of 32")
    from stairloc.training.trainer import normalise_device

    try:
        dev = torch.device(normalise_device(device))
    except RuntimeError:
        raise InputError(f"--device {device}: expected cpu, cuda, cuda:N or N") from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise InputError(f"--device {device}: CUDA is not available here (use --device cpu)")
    m = evaluate(model.to(dev), items, size, dev, batch_size=batch, protocol=protocol)
    if plots:
        plot_results(m, spec.names, plots)
    out = public_metrics(m, spec.names)
    out.update(split=split, img=size, weights=str(weights), data=str(data), protocol=protocol)
    return out


def format_table(metrics: dict) -> str:
    n_boxes = sum(c["instances"] for c in metrics["per_class"])
    rows = [f"{'class':<14}{'images':>7}{'boxes':>7}{'P':>8}{'R':>8}{'F1':>8}{'mAP50':>8}"
            f"{'mAP50-95':>10}",
            f"{'all':<14}{metrics['images']:>7}{n_boxes:>7}"
            f"{metrics['precision']:>8.3f}{metrics['recall']:>8.3f}{metrics['f1']:>8.3f}"
            f"{metrics['map50']:>8.3f}{metrics['map50_95']:>10.3f}"]
    for c in metrics["per_class"]:
        rows.append(f"{c['name']:<14}{'':>7}{c['instances']:>7}{c['precision']:>8.3f}"
                    f"{c['recall']:>8.3f}{c['f1']:>8.3f}{c['ap50']:>8.3f}{c['ap50_95']:>10.3f}")
    rows.append(f"best-F1 confidence {metrics['best_conf']:.3f}; "
                f"{metrics['ms_per_image']:.1f} ms per image at {metrics['img']} px")
    return "\n".join(rows)


def run_val(data: str, weights: str, split: str, img: int | None, device: str, batch: int,
            json_out: str | None, plots: str | None, protocol: str = "stairloc") -> dict:
    metrics = validate_checkpoint(data, weights, split, img, device, batch, plots, protocol)
    if json_out:
        write_json_atomic(json_out, metrics)
    metrics["table"] = format_table(metrics)
    return metrics
