"""Stair detector runtime for YOLOv5-format ONNX models: letterbox, decode, class-aware NMS.

The model takes (1, 3, S, S) RGB in [0, 1] and returns (1, N, 5 + nc) decoded rows
(cx, cy, w, h in input pixels, objectness, class scores), as YOLOv5's exporter writes them.
Boxes come back as [x0, y0, x1, y1] in the original image's pixels.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from stairloc.inference.common.errors import ModelFormatError
from stairloc.inference.onnx_session import metadata, open_session, static_dim
from stairloc.inference.tensor import nchw_from_uint8

#: Offset between classes in class-aware NMS (YOLOv5's max_wh): boxes of different classes
#: never overlap after it.
_CLASS_OFFSET = 7680.0


@dataclass(frozen=True)
class Letterbox:
    """How an image was fitted into the square network input: scale, then (left, top) padding."""

    scale: float
    pad_left: int
    pad_top: int

    def to_image(self, xyxy: np.ndarray, width: int, height: int) -> np.ndarray:
        """Input-pixel boxes -> image-pixel boxes, clipped to the image."""
        out = (np.asarray(xyxy, dtype=np.float64)
               - [self.pad_left, self.pad_top, self.pad_left, self.pad_top]) / self.scale
        out[:, [0, 2]] = out[:, [0, 2]].clip(0, width)
        out[:, [1, 3]] = out[:, [1, 3]].clip(0, height)
        return out


def letterbox(rgb: np.ndarray, size: int, fill: int = 114) -> tuple[np.ndarray, Letterbox]:
    """Resize keeping the aspect ratio and pad to ``size`` x ``size`` (YOLOv5's rule)."""
    h, w = rgb.shape[:2]
    r = min(size / h, size / w)
    nw, nh = round(w * r), round(h * r)
    img = rgb if (nw, nh) == (w, h) else cv2.resize(rgb, (nw, nh), interpolation=cv2.INTER_LINEAR)
    dw, dh = (size - nw) / 2, (size - nh) / 2
    top, bottom = round(dh - 0.1), round(dh + 0.1)
    left, right = round(dw - 0.1), round(dw + 0.1)
    img = cv2.copyMakeBorder(img, top, bottom, left, right, cv2.BORDER_CONSTANT,
                             value=(fill, fill, fill))
    return img, Letterbox(r, left, top)


def nms(boxes: np.ndarray, scores: np.ndarray, iou_threshold: float) -> np.ndarray:
    """Greedy non-maximum suppression of boxes [x0, y0, x1, y1]; indices of the kept boxes, best
    first. A box is dropped when its IoU with a kept, higher-scoring box exceeds the threshold
    (OpenCV's implementation: the same rule as a numpy loop, ~3x faster on many boxes)."""
    if len(boxes) == 0:
        return np.zeros(0, dtype=np.int64)
    xywh = np.column_stack((boxes[:, :2], boxes[:, 2:] - boxes[:, :2])).astype(np.float64)
    keep = cv2.dnn.NMSBoxes(xywh, np.asarray(scores, np.float32), 0.0, float(iou_threshold))
    return np.asarray(keep, dtype=np.int64).reshape(-1)


@dataclass(frozen=True)
class Detections:
    """Boxes (N, 4) [x0, y0, x1, y1] image pixels, confidences (N,), class ids (N,)."""

    xyxy: np.ndarray
    conf: np.ndarray
    cls: np.ndarray

    def __len__(self) -> int:
        return len(self.xyxy)


def postprocess(raw: np.ndarray, conf_threshold: float, iou_threshold: float,
                max_det: int = 300, multi_label: bool = False) -> Detections:
    """YOLOv5 rows (N, 5 + nc) in input pixels -> detections after class-aware NMS.

    ``multi_label``: a box gives one detection per class scoring above the threshold (as
    YOLOv5's validation does), instead of one for its best class."""
    rows = raw[raw[:, 4] > conf_threshold]
    if len(rows) == 0:
        return Detections(np.zeros((0, 4)), np.zeros(0), np.zeros(0, dtype=np.int64))
    cls_scores = rows[:, 5:] * rows[:, 4:5]
    if multi_label:
        r, cls = np.nonzero(cls_scores > conf_threshold)
        rows, conf = rows[r], cls_scores[r, cls]
    else:
        cls = cls_scores.argmax(axis=1)
        conf = cls_scores[np.arange(len(rows)), cls]
        ok = conf > conf_threshold
        rows, cls, conf = rows[ok], cls[ok], conf[ok]
    xy, wh = rows[:, :2], rows[:, 2:4]
    xyxy = np.concatenate([xy - wh / 2, xy + wh / 2], axis=1)
    keep = nms(xyxy + cls[:, None] * _CLASS_OFFSET, conf, iou_threshold)[:max_det]
    return Detections(xyxy[keep], conf[keep], cls[keep].astype(np.int64))


class YoloOnnxDetector:
    """A YOLOv5-format ONNX detector. Metadata ``names`` (JSON list or dict) names the classes."""

    #: ms of the last detect() in the network (0 before the first).
    last_net_ms: float = 0.0

    def __init__(self, model: str | Path | bytes, conf_threshold: float = 0.25,
                 iou_threshold: float = 0.45, input_size: int | None = None,
                 threads: int | None = None) -> None:
        self.path = "<in-memory model>" if isinstance(model, bytes) else Path(model)
        self.session = open_session(model, "a YOLOv5-format detector", threads)
        inputs, outputs = self.session.get_inputs(), self.session.get_outputs()
        if len(inputs) != 1 or len(inputs[0].shape) != 4 or static_dim(inputs[0].shape[1]) != 3:
            raise ModelFormatError(f"{self.path}: not a YOLOv5-format detector (expected one "
                                   f"input of shape (1, 3, S, S), found "
                                   f"{[i.shape for i in inputs]})")
        out_shape = outputs[0].shape
        n_cols = static_dim(out_shape[2]) if len(out_shape) == 3 else None
        if n_cols is None or n_cols < 6:
            raise ModelFormatError(f"{self.path}: not a YOLOv5-format detector (expected an "
                                   f"output of shape (1, N, 5 + nc), found {out_shape})")
        meta = metadata(self.session)
        fixed = static_dim(inputs[0].shape[2])
        if input_size and fixed and int(input_size) != fixed:
            raise ModelFormatError(f"{self.path}: exported for {fixed}x{fixed} input, asked for "
                                   f"{input_size} (export with --dynamic for other sizes)")
        self.input_size = int(input_size or fixed or meta.get("imgsz", meta.get("input_size", 640)))
        self.input_name = inputs[0].name
        self.nc = n_cols - 5
        self.names = _class_names(meta.get("names"), self.nc)
        self.conf_threshold, self.iou_threshold = conf_threshold, iou_threshold

    def preprocess(self, rgb: np.ndarray) -> tuple[np.ndarray, Letterbox]:
        img, lb = letterbox(rgb, self.input_size)
        return nchw_from_uint8(img, 1.0 / 255.0, 0.0), lb

    def detect(self, rgb: np.ndarray) -> Detections:
        """Detections in the pixels of ``rgb`` (H, W, 3) uint8 RGB."""
        x, lb = self.preprocess(rgb)
        t = time.perf_counter()
        raw = self.session.run(None, {self.input_name: x})[0][0]
        self.last_net_ms = (time.perf_counter() - t) * 1e3
        det = postprocess(raw, self.conf_threshold, self.iou_threshold)
        h, w = rgb.shape[:2]
        return Detections(lb.to_image(det.xyxy, w, h), det.conf, det.cls)


def _class_names(raw: str | None, nc: int) -> list[str]:
    if raw:
        try:
            names = json.loads(raw)
        except json.JSONDecodeError:
            try:  # YOLOv5's exporter writes str(dict): {0: 'person', ...}
                import ast
                names = ast.literal_eval(raw)
            except (ValueError, SyntaxError):
                names = None
        if isinstance(names, dict):
            names = [str(names[k]) for k in sorted(names, key=int)]
        if isinstance(names, list) and len(names) == nc:
            return [str(n) for n in names]
    return [f"class{i}" for i in range(nc)]
