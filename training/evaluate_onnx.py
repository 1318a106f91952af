"""Validation of an exported ONNX detector (a file or a bundle's) on a YOLO dataset split.

The same metrics as :func:`stairloc.training.evaluate.evaluate` (the runtime's letterbox and
NMS at confidence 0.001 and IoU 0.6; boxes in each image's own pixels), computed through
onnxruntime, so that a shipped model is scored as the robot runs it, without its checkpoint and
without torch.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import cv2
from tqdm import tqdm

from stairloc.data.geometric import normalized_to_pixels
from stairloc.data.yolo_dataset import LabeledImage
from stairloc.inference.common.errors import InputError
from stairloc.inference.detector import YoloOnnxDetector, postprocess
from stairloc.training.metrics import DetectionStats


def evaluate_onnx(detector: YoloOnnxDetector, items: Sequence[LabeledImage],
                  conf: float = 0.001, iou: float = 0.6, protocol: str = "stairloc",
                  progress: bool = False) -> dict:
    """Metrics of ``detector`` on ``items`` (see :class:`DetectionStats.compute`) plus
    ``ms_per_image`` (preprocessing, network and NMS, one image at a time) and ``images``."""
    stats = DetectionStats(detector.nc, protocol)
    seconds = 0.0
    for item in tqdm(items, desc="val", unit="image", disable=not progress, leave=False):
        bgr = cv2.imread(str(item.path), cv2.IMREAD_COLOR)
        if bgr is None:
            raise InputError(f"{item.path}: cannot read the image (it was readable when checked)")
        rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
        h, w = rgb.shape[:2]
        t0 = time.perf_counter()
        x, lb = detector.preprocess(rgb)
        raw = detector.session.run(None, {detector.input_name: x})[0][0]
        det = postprocess(raw, conf, iou, multi_label=protocol == "yolov5")
        seconds += time.perf_counter() - t0
        boxes = normalized_to_pixels(item.boxes, w, h)
        stats.add(lb.to_image(det.xyxy, w, h), det.conf, det.cls, boxes[:, 1:5], boxes[:, 0])
    out = stats.compute()
    out["ms_per_image"] = 1000.0 * seconds / max(len(items), 1)
    out["images"] = len(items)
    return out
