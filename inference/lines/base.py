"""The line-segment runtime interface shared by every backend.

A backend takes an RGB uint8 image (H, W, 3) and returns segments in that image's pixels,
[u0, v0, u1, v1] with (u, v) = (column, row). :func:`detect_in_roi` runs one on a crop and maps
the segments back to full-image pixels.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np


@dataclass(frozen=True)
class Segments:
    """Line segments (N, 4) float32 [u0, v0, u1, v1] in pixels, and a score (N,) each."""

    xyxy: np.ndarray
    scores: np.ndarray

    @staticmethod
    def empty() -> Segments:
        return Segments(np.zeros((0, 4), np.float32), np.zeros(0, np.float32))

    def __len__(self) -> int:
        return len(self.xyxy)

    def shifted(self, du: float, dv: float) -> Segments:
        return Segments(self.xyxy + np.array([du, dv, du, dv], np.float32), self.scores)

    def subset(self, mask: np.ndarray) -> Segments:
        return Segments(self.xyxy[mask], self.scores[mask])

    @property
    def lengths(self) -> np.ndarray:
        return np.hypot(self.xyxy[:, 2] - self.xyxy[:, 0], self.xyxy[:, 3] - self.xyxy[:, 1])


class LineDetector(Protocol):
    """Anything that finds line segments in an RGB image. ``name`` goes into every result;
    ``last_net_ms`` is the time (ms) its last ``detect`` spent in the line model itself (the
    network, or LSD's own detection), which the latency benchmark reports apart from the
    pre- and post-processing."""

    name: str
    last_net_ms: float

    def detect(self, rgb: np.ndarray) -> Segments:
        """Segments in the pixels of ``rgb`` (H, W, 3) uint8, RGB order."""
        ...


@runtime_checkable
class SplitLineDetector(LineDetector, Protocol):
    """A line model that also runs in three parts, so that a stream can put its network in a
    thread of its own: ``prepare`` (image -> network input and its size), ``raw`` (the
    network) and ``decode`` (its output -> segments in the prepared image's pixels).
    ``detect(rgb)`` is ``decode(raw(x), size)`` with ``x, size = prepare(rgb)``."""

    def prepare(self, rgb: np.ndarray) -> tuple[np.ndarray | None, tuple[int, int]]: ...

    def raw(self, x: np.ndarray) -> Any: ...

    def decode(self, raw: Any, size: tuple[int, int]) -> Segments: ...


def crop_roi(rgb: np.ndarray, roi: tuple[int, int, int, int] | None
             ) -> tuple[np.ndarray, tuple[int, int]]:
    """``rgb[y0:y1, x0:x1]`` (contiguous) and its offset (x0, y0) in image pixels."""
    if roi is None:
        return rgb, (0, 0)
    x0, y0, x1, y1 = roi
    return np.ascontiguousarray(rgb[y0:y1, x0:x1]), (x0, y0)


def detect_in_roi(detector: LineDetector, rgb: np.ndarray,
                  roi: tuple[int, int, int, int] | None) -> Segments:
    """Run ``detector`` on ``rgb[y0:y1, x0:x1]`` and return segments in full-image pixels."""
    crop, (x0, y0) = crop_roi(rgb, roi)
    segments = detector.detect(crop)
    return segments if roi is None else segments.shifted(x0, y0)
