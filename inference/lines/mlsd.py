"""M-LSD line segments from an ONNX model, with numpy pre-processing and decoding.

Pre-processing (as the published model expects): RGB resized to S x S with area interpolation,
a fourth channel of ones appended, every channel scaled x / 127.5 - 1, NCHW float32. The model
returns 9 tri-point maps at S/2; decoding: sigmoid of map 0, 3x3 peak suppression, the top k
peaks above a score threshold, end points = centre + displacement (maps 1..4), segments longer
than a threshold (in output-map pixels), then scaled to the input image's pixels.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from stairloc.inference.common.dataclass_config import NON_NEGATIVE, POSITIVE, limits
from stairloc.inference.common.errors import ModelFormatError
from stairloc.inference.lines.base import Segments
from stairloc.inference.onnx_session import metadata, open_session, static_dim
from stairloc.inference.tensor import nchw_from_uint8


@dataclass(frozen=True)
class MLSDDecodeConfig:
    """Decoding thresholds; the published defaults."""

    _limits = POSITIVE   # numeric fields without limits of their own

    score_threshold: float = field(default=0.10, metadata=limits(NON_NEGATIVE))
    #: output-map pixels (256 grid at 512 input)
    length_threshold: float = field(default=20.0, metadata=limits(NON_NEGATIVE))
    top_k: int = 200


def mlsd_preprocess(rgb: np.ndarray, size: int) -> np.ndarray:
    """RGB uint8 (H, W, 3) -> (1, 4, size, size) float32 network input."""
    resized = cv2.resize(rgb, (size, size), interpolation=cv2.INTER_AREA)
    x = np.empty((1, 4, size, size), np.float32)
    nchw_from_uint8(resized, 1.0 / 127.5, -1.0, out=x)
    x[0, 3] = 1.0 / 127.5 - 1.0  # the channel of ones, normalised like the others
    return x


def _max_pool3(a: np.ndarray) -> np.ndarray:
    """3x3 maximum filter; outside the map counts as -inf (OpenCV's default for dilation)."""
    return cv2.dilate(a, np.ones((3, 3), np.uint8))


def mlsd_decode(tp: np.ndarray, image_size: tuple[int, int], input_size: int,
                cfg: MLSDDecodeConfig = MLSDDecodeConfig()) -> Segments:
    """Decode one (9, S/2, S/2) tri-point output into segments in pixels of an image
    ``image_size`` = (width, height) that was resized to ``input_size`` for the network."""
    # Peaks and ranking on the logits (the sigmoid is monotonic), the sigmoid for the top k only.
    logits = tp[0].astype(np.float32)
    flat = np.where(logits == _max_pool3(logits), logits, -np.inf).reshape(-1)
    k = min(cfg.top_k, flat.size)
    idx = np.argpartition(-flat, k - 1)[:k]
    idx = idx[np.argsort(-flat[idx], kind="stable")]
    # Non-peaks (-inf) clipped to a logit whose score is ~1e-35, far below any threshold.
    score = 1.0 / (1.0 + np.exp(-np.maximum(flat[idx].astype(np.float64), -80.0)))
    w_map = logits.shape[1]
    y, x = np.divmod(idx, w_map)
    disp = tp[1:5].reshape(4, -1)[:, idx]
    x0, y0, x1, y1 = x + disp[0], y + disp[1], x + disp[2], y + disp[3]
    length = np.hypot(x1 - x0, y1 - y0)
    keep = (score > cfg.score_threshold) & (length > cfg.length_threshold)
    seg = np.stack([x0, y0, x1, y1], axis=1)[keep] * (input_size / w_map)
    width, height = image_size
    seg *= np.array([width / input_size, height / input_size] * 2)
    return Segments(seg.astype(np.float32), score[keep].astype(np.float32))


class MLSDOnnxLineDetector:
    """An M-LSD ONNX model (``stairloc export mlsd``) run by onnxruntime."""

    #: ms of the last detect() in the network (0 before the first).
    last_net_ms: float = 0.0

    name = "mlsd-onnx"

    def __init__(self, model: str | Path | bytes, cfg: MLSDDecodeConfig = MLSDDecodeConfig(),
                 threads: int | None = None) -> None:
        self.path = "<in-memory model>" if isinstance(model, bytes) else Path(model)
        self.cfg = cfg
        self.session = open_session(model, "an M-LSD", threads)
        inputs, outputs = self.session.get_inputs(), self.session.get_outputs()
        if len(inputs) != 1 or len(inputs[0].shape) != 4 or static_dim(inputs[0].shape[1]) != 4:
            raise ModelFormatError(f"{self.path}: not an M-LSD model (expected one input of shape "
                                   f"(N, 4, S, S), found {[i.shape for i in inputs]})")
        if len(outputs) != 1 or len(outputs[0].shape) != 4 or static_dim(outputs[0].shape[1]) != 9:
            raise ModelFormatError(f"{self.path}: not an M-LSD model (expected one output of "
                                   f"shape (N, 9, S/2, S/2), found {[o.shape for o in outputs]})")
        meta = metadata(self.session)
        size = static_dim(inputs[0].shape[2]) or int(meta.get("input_size", 512))
        self.input_size = size
        self.input_name = inputs[0].name

    def raw(self, x: np.ndarray) -> np.ndarray:
        """The network's output for a pre-processed input (B, 4, S, S)."""
        return self.session.run(None, {self.input_name: x})[0]

    # detect() in three parts, so that a stream can run the network alone in its thread
    # (Pipeline.lines_input, lines_stage, and the decoding in geometry_stage).
    def prepare(self, rgb: np.ndarray) -> tuple[np.ndarray | None, tuple[int, int]]:
        """The network input for ``rgb`` (None for an image under 2 x 2 px) and its size
        (width, height) in pixels, which :meth:`decode` needs."""
        h, w = rgb.shape[:2]
        return (None if h < 2 or w < 2 else mlsd_preprocess(rgb, self.input_size)), (w, h)

    def decode(self, raw: np.ndarray, size: tuple[int, int]) -> Segments:
        """Segments in the pixels of the image of ``size`` from the output of :meth:`raw`."""
        return mlsd_decode(raw[0], size, self.input_size, self.cfg)

    def detect(self, rgb: np.ndarray) -> Segments:
        x, size = self.prepare(rgb)
        if x is None:
            return Segments.empty()
        t = time.perf_counter()
        raw = self.raw(x)
        self.last_net_ms = (time.perf_counter() - t) * 1e3
        return self.decode(raw, size)
