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
from stairloc.inference.onnx_session import open_session, static_dim
from stairloc.inference.tensor import nchw_from_uint8

#: The input side of a model exported with a dynamic size (``stairloc export mlsd --dynamic``;
#: every bundle's): the region at its own resolution, ceil(max(w, h) / 32) * 32, within
#: [min_input_size, input_size], instead of the published 512 for every region. The network's
#: cost goes with the input's area (2-core AMD EPYC 7002, AVX2, one thread: 256: 30 ms, 320: 46,
#: 384: 72, 512: 120-128). Measured on 2026-12-17 (docs/method.md, "M-LSD's input size"): on the
#: localization benchmark's 112 frames with the true box, 256 for every region found as many
#: flights as 512 (85 vs 81; first step 5.1 vs 6.1 cm median), but on real photos (stairs-rf
#: valid, each true box; ``stairloc bench mlsd-input``) it kept 76 % of the long lines 512 finds,
#: this rule 79 % (384: 87 %), and on simulated stereo depth its first step was twice as far off
#: (this rule: within 9 % of 512's).
DEFAULT_INPUT_SIZE = 512
DEFAULT_MIN_INPUT_SIZE = 256


@dataclass(frozen=True)
class MLSDDecodeConfig:
    """Decoding thresholds (the published defaults) and the input size of a dynamic model."""

    _limits = POSITIVE   # numeric fields without limits of their own

    score_threshold: float = field(default=0.10, metadata=limits(NON_NEGATIVE))
    #: output-map pixels at a 512 input (a 256 grid); scaled with the input size, so that a
    #: smaller input keeps the same share of the region
    length_threshold: float = field(default=20.0, metadata=limits(NON_NEGATIVE))
    top_k: int = 200
    #: pixels, multiples of 32, for models with a dynamic size: the largest input (and a
    #: region's at least this large) and the smallest (a smaller region is upsampled to it)
    input_size: int = DEFAULT_INPUT_SIZE
    min_input_size: int = DEFAULT_MIN_INPUT_SIZE


def mlsd_preprocess(rgb: np.ndarray, size: int | tuple[int, int]) -> np.ndarray:
    """RGB uint8 (H, W, 3) -> (1, 4, Sh, Sw) float32 network input; ``size`` is S (square) or
    (Sw, Sh)."""
    sw, sh = (size, size) if isinstance(size, int) else size
    resized = cv2.resize(rgb, (sw, sh), interpolation=cv2.INTER_AREA)
    x = np.empty((1, 4, sh, sw), np.float32)
    nchw_from_uint8(resized, 1.0 / 127.5, -1.0, out=x)
    x[0, 3] = 1.0 / 127.5 - 1.0  # the channel of ones, normalised like the others
    return x


def _max_pool3(a: np.ndarray) -> np.ndarray:
    """3x3 maximum filter; outside the map counts as -inf (OpenCV's default for dilation)."""
    return cv2.dilate(a, np.ones((3, 3), np.uint8))


def mlsd_decode(tp: np.ndarray, image_size: tuple[int, int],
                cfg: MLSDDecodeConfig = MLSDDecodeConfig()) -> Segments:
    """Decode one (9, Sh/2, Sw/2) tri-point output into segments in pixels of an image
    ``image_size`` = (width, height) that was resized to the network's input (Sw, Sh)."""
    # Peaks and ranking on the logits (the sigmoid is monotonic), the sigmoid for the top k only.
    logits = tp[0].astype(np.float32)
    flat = np.where(logits == _max_pool3(logits), logits, -np.inf).reshape(-1)
    k = min(cfg.top_k, flat.size)
    idx = np.argpartition(-flat, k - 1)[:k]
    idx = idx[np.argsort(-flat[idx], kind="stable")]
    # Non-peaks (-inf) clipped to a logit whose score is ~1e-35, far below any threshold.
    score = 1.0 / (1.0 + np.exp(-np.maximum(flat[idx].astype(np.float64), -80.0)))
    h_map, w_map = logits.shape
    y, x = np.divmod(idx, w_map)
    disp = tp[1:5].reshape(4, -1)[:, idx]
    x0, y0, x1, y1 = x + disp[0], y + disp[1], x + disp[2], y + disp[3]
    length = np.hypot(x1 - x0, y1 - y0)
    # The threshold is the published one at a 512 input (a 256 map), scaled with the map.
    min_length = cfg.length_threshold * (np.sqrt(w_map * h_map) / 256.0)
    keep = (score > cfg.score_threshold) & (length > min_length)
    width, height = image_size
    seg = np.stack([x0, y0, x1, y1], axis=1)[keep]
    seg *= np.array([width / w_map, height / h_map] * 2)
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
        fixed = static_dim(inputs[0].shape[2])
        #: whether the model takes any multiple of 32 (then sized per region, see input_side)
        self.dynamic = fixed is None
        #: the largest input side (a fixed model's only one)
        self.input_size = fixed or cfg.input_size
        self.min_input_size = self.input_size if fixed else min(cfg.min_input_size,
                                                                cfg.input_size)
        if self.input_size % 32 or self.min_input_size % 32 or self.min_input_size <= 0:
            raise ModelFormatError(f"{self.path}: input sizes {self.min_input_size}.."
                                   f"{self.input_size} are not positive multiples of 32 "
                                   "(lines.mlsd.input_size, min_input_size)")
        self.input_name = inputs[0].name

    def input_side(self, width: int, height: int) -> int:
        """The network input side S (S x S) for an image of ``width`` x ``height`` pixels: its
        larger side rounded up to a multiple of 32, within [min_input_size, input_size]."""
        side = -(-max(width, height) // 32) * 32
        return int(min(max(side, self.min_input_size), self.input_size))

    def raw(self, x: np.ndarray) -> np.ndarray:
        """The network's output for a pre-processed input (B, 4, S, S)."""
        return self.session.run(None, {self.input_name: x})[0]

    # detect() in three parts, so that a stream can run the network alone in its thread
    # (Pipeline.lines_input, lines_stage, and the decoding in geometry_stage).
    def prepare(self, rgb: np.ndarray) -> tuple[np.ndarray | None, tuple[int, int]]:
        """The network input for ``rgb`` (None for an image under 2 x 2 px) and its size
        (width, height) in pixels, which :meth:`decode` needs."""
        h, w = rgb.shape[:2]
        return (None if h < 2 or w < 2 else mlsd_preprocess(rgb, self.input_side(w, h))), (w, h)

    def decode(self, raw: np.ndarray, size: tuple[int, int]) -> Segments:
        """Segments in the pixels of the image of ``size`` from the output of :meth:`raw`."""
        return mlsd_decode(raw[0], size, self.cfg)

    def detect(self, rgb: np.ndarray) -> Segments:
        x, size = self.prepare(rgb)
        if x is None:
            return Segments.empty()
        t = time.perf_counter()
        raw = self.raw(x)
        self.last_net_ms = (time.perf_counter() - t) * 1e3
        return self.decode(raw, size)
