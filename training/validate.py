"""``stairloc val``: a detector's COCO-style metrics on one split of a YOLO dataset.

The detector is a checkpoint (needs torch), an exported ONNX file, or a bundle's detector at one
of its precisions (onnxruntime only: a shipped model is scored as the robot runs it).
"""

from __future__ import annotations

import logging
from pathlib import Path

from stairloc.data.yolo_dataset import check_split, load_data_yaml
from stairloc.inference.common.atomic import write_json_atomic
from stairloc.inference.common.errors import InputError
from stairloc.training.metrics import PROTOCOLS, public_metrics

log = logging.getLogger(__name__)


def is_onnx_source(weights: str | Path | None, bundle: str | Path | None) -> bool:
    """Whether ``stairloc val`` scores through onnxruntime (no torch needed)."""
    return bundle is not None or str(weights).lower().endswith(".onnx")


def _onnx_detector(weights: str | Path | None, bundle: str | Path | None,
                   precision: str | None, img: int | None):
    """The ONNX detector to score, and what it is (for the record)."""
    from stairloc.inference.detector import YoloOnnxDetector

    if bundle is not None:
        from stairloc.inference.bundle import load_bundle
        from stairloc.inference.pipeline import resolve_bundle_name

        b = load_bundle(resolve_bundle_name(bundle), precision)
        if b.detector is None:
            raise InputError(f"--bundle {bundle}: the bundle has no detector to score")
        return YoloOnnxDetector(b.detector, input_size=img), {
            "bundle": str(b.root), "model_precision": b.precision,
            "weights": str(b.detector)}
    if precision is not None:
        raise InputError("--precision: only with --bundle (an ONNX file is one precision)")
    return YoloOnnxDetector(weights, input_size=img), {"weights": str(weights)}


def validate_checkpoint(data: str | Path, weights: str | Path | None, split: str = "val",
                        img: int | None = None, device: str = "cpu", batch: int = 16,
                        plots: str | Path | None = None, protocol: str = "stairloc",
                        bundle: str | Path | None = None, precision: str | None = None
                        ) -> dict:
    """Metrics (``map50``, ``map50_95``, ``per_class``, ``ms_per_image``...) of ``weights``
    (a checkpoint or an ONNX file) or of ``bundle``'s detector at ``precision``;
    ``protocol``: see :mod:`stairloc.training.metrics`."""
    if protocol not in PROTOCOLS:
        raise InputError(f"--protocol {protocol}: expected {' or '.join(PROTOCOLS)}")
    if bundle is None and weights is None:
        raise InputError("give --weights CKPT.pt|DET.onnx or --bundle DIR|default")
    if bundle is not None and weights is not None:
        raise InputError("--weights and --bundle both name a detector: give one")
    spec = load_data_yaml(data)
    if img is not None and img % 32:
        raise InputError(f"--img {img}: expected a multiple of 32")
    if is_onnx_source(weights, bundle):
        from stairloc.training.evaluate_onnx import evaluate_onnx

        det, source = _onnx_detector(weights, bundle, precision, img)
        nc, names, size = det.nc, spec.names, det.input_size
        what = source
    else:
        if precision is not None:
            raise InputError("--precision: only with --bundle")
        import torch

        from stairloc.training.checkpoint import load_detector

        model, info = load_detector(weights)
        nc, names = model.nc, spec.names
        size = int(img or info.get("img") or 640)
        what = {"weights": str(weights)}
    if nc != spec.nc:
        raise InputError(f"{what.get('bundle', what['weights'])}: has {nc} classes, {data} "
                         f"{spec.nc}")
    items, report = check_split(spec, split)
    for line in report.lines():
        log.warning("%s %s: %s", spec.yaml_path, split, line)
    if is_onnx_source(weights, bundle):
        m = evaluate_onnx(det, items, protocol=protocol)
    else:
        from stairloc.training.evaluate import evaluate
        from stairloc.training.trainer import normalise_device

        try:
            dev = torch.device(normalise_device(device))
        except RuntimeError:
            raise InputError(f"--device {device}: expected cpu, cuda, cuda:N or N") from None
        if dev.type == "cuda" and not torch.cuda.is_available():
            raise InputError(f"--device {device}: CUDA is not available here (use --device cpu)")
        m = evaluate(model.to(dev), items, size, dev, batch_size=batch, protocol=protocol)
    if plots:
        from stairloc.training.evaluate import plot_results

        plot_results(m, names, plots)
    out = public_metrics(m, names)
    out.update(split=split, img=size, data=str(data), protocol=protocol, **what)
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


def run_val(data: str, weights: str | None, split: str, img: int | None, device: str, batch: int,
            json_out: str | None, plots: str | None, protocol: str = "stairloc",
            bundle: str | None = None, precision: str | None = None) -> dict:
    metrics = validate_checkpoint(data, weights, split, img, device, batch, plots, protocol,
                                  bundle, precision)
    if json_out:
        write_json_atomic(json_out, metrics)
    metrics["table"] = format_table(metrics)
    return metrics
