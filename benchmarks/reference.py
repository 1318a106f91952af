"""The reference pipeline that ``stairloc bench latency --reference`` compares against: the
paper's cascade as a torch user would run it, YOLOv5n at 640 x 640 and M-LSD-tiny at 512 x 512 in
torch eager fp32 (the project's own torch modules, BatchNorm folded as for any inference), with
the same pre/post-processing, config and geometry as the pipeline under test. Only the two
networks differ, so the ratio of frames/s is what the exported models buy.

The detector's weights only change which boxes it finds, not its cost; without a checkpoint it
is YOLOv5n freshly initialised for two classes (nothing AGPL-3.0 needed to time it), and the
benchmark runs the lines and geometry on the whole image wherever no box is found, as it does
for every pipeline it times. M-LSD needs its real weights: the segments it finds set the
geometry's work.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import torch

from stairloc.inference.lines.base import Segments
from stairloc.inference.lines.mlsd import MLSDDecodeConfig, mlsd_decode, mlsd_preprocess

REFERENCE_DETECTOR_SIZE = 640
REFERENCE_LINES_SIZE = 512


class TorchMLSDLines:
    """M-LSD-tiny in torch eager fp32 with the ONNX runtime's interface (prepare, raw, decode)."""

    name = "mlsd-torch-fp32"

    def __init__(self, weights: str | Path, cfg: MLSDDecodeConfig = MLSDDecodeConfig(),
                 size: int = REFERENCE_LINES_SIZE) -> None:
        from stairloc.training.mlsd import load_mlsd_tiny

        self.model = load_mlsd_tiny(weights)
        self.cfg, self.input_size = cfg, size
        self.last_net_ms = 0.0

    def prepare(self, rgb: np.ndarray) -> tuple[np.ndarray | None, tuple[int, int]]:
        h, w = rgb.shape[:2]
        return (None if h < 2 or w < 2 else mlsd_preprocess(rgb, self.input_size)), (w, h)

    @torch.no_grad()
    def raw(self, x: np.ndarray) -> np.ndarray:
        t = time.perf_counter()
        out = self.model(torch.from_numpy(x)).numpy()
        self.last_net_ms = (time.perf_counter() - t) * 1e3
        return out

    def decode(self, raw: np.ndarray, size: tuple[int, int]) -> Segments:
        return mlsd_decode(raw[0], size, self.cfg)

    def detect(self, rgb: np.ndarray) -> Segments:
        x, size = self.prepare(rgb)
        return Segments.empty() if x is None else self.decode(self.raw(x), size)


def reference_detector(weights: str | Path | None, conf: float, iou: float):
    """YOLOv5n at 640 in torch: ``weights`` (a checkpoint), or freshly initialised."""
    from stairloc.training.torch_detector import TorchDetector
    from stairloc.training.yolo_model import YoloV5, load_arch

    if weights:
        return TorchDetector(weights, conf, iou, REFERENCE_DETECTOR_SIZE)
    torch.manual_seed(0)
    model = YoloV5(load_arch("yolov5n", nc=2), names=["stair_down", "stair_up"])
    return TorchDetector("<yolov5n, initialised>", conf, iou, REFERENCE_DETECTOR_SIZE,
                         model=model)


def reference_pipeline(mlsd_weights: str | Path, config, threads: int,
                       detector_weights: str | Path | None = None):
    """The reference cascade with ``config`` (a PipelineConfig), torch on ``threads`` threads."""
    from stairloc.inference.pipeline import Pipeline

    torch.set_num_threads(int(threads))
    det = reference_detector(detector_weights, config.detector.conf_threshold,
                             config.detector.iou_threshold)
    return Pipeline(config, TorchMLSDLines(mlsd_weights, config.lines.mlsd), det)
