"""``stairloc export detector``: a detector checkpoint as one ONNX file for the runtime.

The graph is the fused model with its Detect decoding, output (1, N, 5 + nc): cx, cy, w, h in
input pixels, objectness, class scores (sigmoids), as FORMATS.md gives YOLOv5's layout. Metadata:
class names, input size, strides, anchors, normalisation, training data, provenance, version.
onnxruntime is checked against torch before anything is written.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stairloc.export.onnx_file import export_onnx, write_model
from stairloc.inference.common.errors import InputError, StairlocError
from stairloc.inference.detector import YoloOnnxDetector, postprocess

log = logging.getLogger(__name__)

#: onnxruntime vs torch: scores (probabilities) to 1e-4 absolute; boxes (input pixels) to 1e-4
#: of the input size (float32 rounding of values up to S; 0.04 px at 416).
TOLERANCE = 1e-4


@dataclass(frozen=True)
class DetectorExportReport:
    path: Path
    img: int
    names: list[str]
    max_abs_diff: float          # over all outputs (box values in pixels)
    max_abs_diff_scores: float
    max_abs_diff_boxes_px: float
    detections: int              # detections (conf 0.25, IoU 0.45) on the check images
    #: Set when the float32 difference exceeded the tolerance and both runtimes were checked
    #: against torch in float64: (torch fp32 vs fp64, onnxruntime vs fp64), the max abs
    #: difference of the scores and of the boxes over the input size.
    float64_check: tuple[float, float] | None = None


def _check_images(img: int, n: int = 2) -> np.ndarray:
    """Deterministic check inputs: smooth random patterns with bright rectangles (B, 3, S, S)."""
    rng = np.random.default_rng(0)
    out = []
    for _ in range(n):
        base = rng.uniform(0.2, 0.8, (3, img // 16, img // 16)).astype(np.float32)
        x = np.repeat(np.repeat(base, 16, 1), 16, 2)
        side = img // 4
        for _ in range(3):
            x0, y0 = rng.integers(0, img - side + 1, 2)
            x[:, y0:y0 + side, x0:x0 + side] = rng.uniform(0, 1, (3, 1, 1))
        out.append(x + rng.normal(0, 0.02, x.shape).astype(np.float32))
    return np.clip(np.stack(out), 0, 1).astype(np.float32)


def _data_images(info: dict, img: int, n: int = 4) -> np.ndarray | None:
    """Up to ``n`` letterboxed validation images of the data the model was trained on."""
    from stairloc.data.yolo_dataset import load_data_yaml, split_images
    from stairloc.inference.detector import letterbox
    from stairloc.inference.frames import read_rgb

    try:
        spec = load_data_yaml(info["data"])
        files = split_images(spec, "val" if "val" in spec.splits else "train")[:n]
        batch = [letterbox(read_rgb(f), img)[0].transpose(2, 0, 1) / 255.0 for f in files]
    except (KeyError, TypeError, StairlocError, OSError):
        return None
    return np.stack(batch).astype(np.float32) if batch else None


def candidates_agree(ref: np.ndarray, got: np.ndarray, conf: float = 0.25,
                     tie: float = 1e-4) -> bool:
    """Both runtimes put the same rows above the confidence threshold (rows within ``tie`` of it
    excepted) with the same best class. NMS is the same code for both, so equal candidates mean
    equal detections up to exact score ties."""
    for r, g in zip(ref, got, strict=True):
        sr = r[:, 5:] * r[:, 4:5]
        sg = g[:, 5:] * g[:, 4:5]
        best_r, best_g = sr.max(1), sg.max(1)
        differ = (best_r > conf) != (best_g > conf)
        if (differ & (np.abs(best_r - conf) > tie)).any():
            return False
        both = (best_r > conf) & (best_g > conf)
        close = np.abs(np.sort(sr[both], 1)[:, -1] - np.sort(sr[both], 1)[:, -2]) <= tie \
            if sr.shape[1] > 1 else np.zeros(int(both.sum()), bool)
        if ((sr[both].argmax(1) != sg[both].argmax(1)) & ~close).any():
            return False
    return True


def detector_metadata(model, info: dict, img: int) -> dict[str, str]:
    from stairloc import __version__

    head = model.detect
    return {
        "stairloc_model": "yolov5_detector",
        "names": json.dumps(list(model.names)),
        "nc": str(model.nc),
        "imgsz": str(img),
        "stride": json.dumps([int(s) for s in head.stride.tolist()]),
        "anchors_px": json.dumps((head.anchors * head.stride.view(-1, 1, 1)).tolist()),
        "input_format": "RGB letterboxed to SxS (pad 114), /255, NCHW float32",
        "output_format": "(1, N, 5+nc): cx, cy, w, h (input pixels), objectness, class scores",
        "training_data": str(info.get("data") or "unknown"),
        "epochs": str(info.get("epochs") or "unknown"),
        "pretrained": str(info.get("pretrained") or "none (trained from scratch)"),
        "stairloc_version": __version__,
    }


def export_detector(weights: str | Path, out: str | Path, img: int | None = None,
                    dynamic: bool = False) -> DetectorExportReport:
    """Load, fuse, export, verify onnxruntime against torch, then write ``out`` atomically."""
    blob, report, _ = build_detector_onnx(weights, img, dynamic, out=out)
    write_model(out, blob)
    return report


def build_detector_onnx(weights: str | Path, img: int | None = None, dynamic: bool = False,
                        check_images: np.ndarray | None = None, out: str | Path = "det.onnx"):
    """(verified ONNX bytes, parity report, the fused torch model). ``check_images``: extra
    (B, 3, S, S) inputs in [0, 1] for the parity check (e.g. calibration images)."""
    import torch

    from stairloc.training.checkpoint import load_detector

    model, info = load_detector(weights)
    img = int(img or info.get("img") or 640)
    if img <= 0 or img % 32:
        raise InputError(f"--img {img}: expected a positive multiple of 32")
    model = model.fuse().eval()
    real = _data_images(info, img) if info.get("data") else None
    x = _check_images(img) if real is None else np.concatenate([real, _check_images(img)])
    if check_images is not None:
        x = np.concatenate([check_images.astype(np.float32), x])
    blob = export_onnx(model, x[:1], input_name="images", output_name="output0",
                       metadata=detector_metadata(model, info, img), dynamic_batch=dynamic,
                       dynamic_size_multiple=32 if dynamic else None)
    with torch.no_grad():
        ref = model(torch.from_numpy(x)).numpy()
    runtime = YoloOnnxDetector(blob, input_size=img)
    got = np.concatenate([runtime.session.run(None, {runtime.input_name: x[k:k + 1]})[0]
                          for k in range(len(x))])
    diff = np.abs(got - ref)
    box_diff, score_diff = float(diff[..., :4].max()), float(diff[..., 4:].max())
    agree, n_det = candidates_agree(ref, got), 0
    for r in ref:
        n_det += len(postprocess(r, 0.25, 0.45))
    log.info("onnxruntime vs torch: scores %.2e, boxes %.2e px; %d detections; same "
             "candidates: %s",
             score_diff, box_diff, n_det, agree)
    within = score_diff <= TOLERANCE and box_diff <= TOLERANCE * img
    exact = None
    if not within and agree:
        # A model with large activations (early in training, say) rounds differently in every
        # float32 runtime. Then onnxruntime passes if it is as close to the exact (float64)
        # result as torch's own float32 run is.
        exact = _float64_check(model, x, ref, got, img)
        within = exact[1] <= max(TOLERANCE, 2.0 * exact[0])
        log.info("float64 reference: torch fp32 %.2e, onnxruntime %.2e", *exact)
    report = DetectorExportReport(Path(out), img, list(model.names), float(diff.max()),
                                  score_diff, box_diff, n_det, exact)
    if not within or not agree:
        extra = "" if exact is None else (f"; against float64: torch {exact[0]:.2e}, "
                                          f"onnxruntime {exact[1]:.2e}")
        raise StairlocError(f"{out}: not written: onnxruntime differs from torch (scores "
                            f"{score_diff:.2e}, boxes {box_diff:.2e} px, detections agree: "
                            f"{agree}{extra})")
    return blob, report, model


def _float64_check(model, x: np.ndarray, ref32: np.ndarray, got: np.ndarray, img: int
                   ) -> tuple[float, float]:
    """Distance from a float64 torch run, (torch fp32, onnxruntime): the max abs difference
    of the scores and of the boxes divided by the input size."""
    import copy

    import torch

    with torch.no_grad():
        exact = copy.deepcopy(model).double()(torch.from_numpy(x).double()).numpy()

    def dist(a: np.ndarray) -> float:
        d = np.abs(a - exact)
        return float(max(d[..., 4:].max(), d[..., :4].max() / img))

    return dist(ref32), dist(got)
