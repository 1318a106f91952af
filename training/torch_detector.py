"""A torch detector with the runtime's interface (letterbox, NMS and box mapping shared with
:mod:`stairloc.inference.detector`), for checkpoints that are not exported yet."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import torch

from stairloc.inference.detector import Detections, letterbox, postprocess
from stairloc.training.checkpoint import load_detector


class TorchDetector:
    """``detect(rgb)`` -> Detections in the image's pixels; conv+BN fused for inference."""

    def __init__(self, weights: str | Path, conf_threshold: float = 0.25,
                 iou_threshold: float = 0.45, input_size: int | None = None,
                 device: str = "cpu", model: torch.nn.Module | None = None) -> None:
        """``model``: an already built YoloV5 to run instead of loading ``weights`` (which then
        only names it)."""
        info: dict = {}
        if model is None:
            model, info = load_detector(weights)
        self.path = Path(weights)
        self.device = torch.device(device)
        self.model = model.fuse().to(self.device).eval()
        self.names = list(model.names)
        self.input_size = int(input_size or info.get("img") or 640)
        self.conf_threshold, self.iou_threshold = conf_threshold, iou_threshold
        self.last_net_ms = 0.0

    @torch.no_grad()
    def raw(self, rgb: np.ndarray):
        """Letterboxed input's decoded rows (N, 5 + nc) and the letterbox."""
        img, lb = letterbox(rgb, self.input_size)
        x = torch.from_numpy(np.ascontiguousarray(img.transpose(2, 0, 1))).to(self.device)
        t = time.perf_counter()
        out = self.model(x[None].float() / 255.0)[0].float().cpu().numpy()
        self.last_net_ms = (time.perf_counter() - t) * 1e3
        return out, lb

    def detect(self, rgb: np.ndarray) -> Detections:
        raw, lb = self.raw(rgb)
        det = postprocess(raw, self.conf_threshold, self.iou_threshold)
        h, w = rgb.shape[:2]
        return Detections(lb.to_image(det.xyxy, w, h), det.conf, det.cls)
