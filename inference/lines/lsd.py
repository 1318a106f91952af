"""OpenCV's classical Line Segment Detector (von Gioi et al.): the backend that needs no weights.

The paper compares its learned detector with classical edge-based ones; LSD is the strongest of
those that ship with OpenCV, and lets the pipeline run where no M-LSD model is installed.
"""

from __future__ import annotations

import time

import cv2
import numpy as np

from stairloc.inference.lines.base import Segments


class LSDLineDetector:
    """``cv2.createLineSegmentDetector`` on the grey image; segments shorter than
    ``min_length_px`` are dropped. LSD gives no confidence, so every score is 1."""

    name = "lsd"
    #: ms of the last detect() in LSD itself (0 before the first).
    last_net_ms: float = 0.0

    def __init__(self, min_length_px: float = 15.0) -> None:
        self.min_length_px = float(min_length_px)
        self._lsd = cv2.createLineSegmentDetector(cv2.LSD_REFINE_STD)

    def detect(self, rgb: np.ndarray) -> Segments:
        if rgb.shape[0] < 2 or rgb.shape[1] < 2:
            return Segments.empty()
        gray = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
        t = time.perf_counter()
        lines = self._lsd.detect(gray)[0]
        # The line model's own time, as an onnxruntime backend reports its network's.
        self.last_net_ms = (time.perf_counter() - t) * 1e3
        if lines is None:
            return Segments.empty()
        xyxy = lines.reshape(-1, 4).astype(np.float32)
        length = np.hypot(xyxy[:, 2] - xyxy[:, 0], xyxy[:, 3] - xyxy[:, 1])
        xyxy = xyxy[length >= self.min_length_px]
        return Segments(xyxy, np.ones(len(xyxy), np.float32))
