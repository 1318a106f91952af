"""Image-folder and video detection (``stairloc detect``): stair boxes in images or a video's
frames from an ONNX model or a torch checkpoint.

ONNX models run in onnxruntime (torch is never imported for them); ``.pt`` checkpoints (official
YOLOv5 or the project's) need the [train] extra and run through the same letterbox and NMS.
Boxes are [x0, y0, x1, y1] in each image's own pixels.
"""

from __future__ import annotations

import sys
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from stairloc.inference.common.atomic import write_bytes_atomic, write_json_atomic
from stairloc.inference.common.errors import InputError, StairlocError
from stairloc.inference.detector import YoloOnnxDetector
from stairloc.inference.frames import read_rgb
from stairloc.inference.visualize import draw_boxes


def open_detector(weights: str | Path, img: int | None, conf: float, iou: float,
                  device: str = "cpu"):
    """A detector with ``detect(rgb) -> Detections``, ``names`` and ``input_size``;
    ``weights='default'``: the packaged default bundle's detector (its default precision)."""
    if str(weights) == "default":
        from stairloc.inference.bundle import load_bundle
        from stairloc.inference.pipeline import resolve_bundle_name

        weights = load_bundle(resolve_bundle_name("default")).detector
    path = Path(weights)
    if not path.is_file():
        raise InputError(f"{path}: no such model file")
    if not 0 < conf < 1 or not 0 < iou < 1:
        raise InputError(f"--conf {conf} / --iou {iou}: expected values in (0, 1)")
    if img is not None and (img <= 0 or img % 32):
        raise InputError(f"--img {img}: expected a positive multiple of 32")
    if path.suffix.lower() == ".onnx":
        return YoloOnnxDetector(path, conf, iou, input_size=img)
    import importlib.util

    if importlib.util.find_spec("torch") is None:
        raise StairlocError(f"{path}: torch checkpoints need torch (pip install "
                            "'stairloc[train]'), or export it: stairloc export detector")
    from stairloc.training.torch_detector import TorchDetector

    return TorchDetector(path, conf, iou, img, device)


def detect_images(weights: str | Path, files: list[Path], img: int | None, conf: float,
                  iou: float, json_out: str | Path, vis_dir: str | Path | None,
                  device: str = "cpu") -> tuple[int, int]:
    """Run the detector on every file; write the JSON (and overlays). (images, boxes)."""
    detector = open_detector(weights, img, conf, iou, device)
    records, total = [], 0
    for path in tqdm(files, desc="detect", unit="img", disable=not sys.stderr.isatty()):
        rgb = read_rgb(path)
        det = detector.detect(rgb)
        total += len(det)
        records.append({"file": path.name,
                        "xyxy": [[round(float(v), 2) for v in b] for b in det.xyxy],
                        "conf": [round(float(c), 5) for c in det.conf],
                        "cls": [int(k) for k in det.cls]})
        if vis_dir:
            bgr = np.ascontiguousarray(rgb[:, :, ::-1])
            _, buf = cv2.imencode(".jpg", draw_boxes(bgr, det.xyxy, det.cls, detector.names,
                                                     det.conf))
            write_bytes_atomic(Path(vis_dir) / f"{path.stem}.jpg", buf.tobytes())
    write_json_atomic(json_out, {"weights": str(weights), "img": detector.input_size,
                                 "names": list(detector.names), "images": records})
    return len(files), total


def detect_video(weights: str | Path, video: Path, img: int | None, conf: float, iou: float,
                 json_out: str | Path, vis_dir: str | Path | None, device: str = "cpu",
                 stride: int = 1) -> tuple[int, int]:
    """Run the detector on every ``stride``-th frame of a video; write the JSON (one record per
    frame: its index and time) and, with ``vis_dir``, ``<vis_dir>/<video stem>.mp4`` with the
    boxes drawn (written whole or not at all). Returns (frames, boxes)."""
    import contextlib

    from stairloc.inference.common.atomic import atomic_path
    from stairloc.inference.frames import video_fps, video_frames

    detector = open_detector(weights, img, conf, iou, device)
    records, total = [], 0
    fps = video_fps(video)
    with contextlib.ExitStack() as stack:
        writer = None
        for index, t, rgb in tqdm(video_frames(video, stride), desc="detect", unit="frame",
                                  disable=not sys.stderr.isatty()):
            det = detector.detect(rgb)
            total += len(det)
            records.append({"frame": index, "time_s": round(t, 4),
                            "xyxy": [[round(float(v), 2) for v in b] for b in det.xyxy],
                            "conf": [round(float(c), 5) for c in det.conf],
                            "cls": [int(k) for k in det.cls]})
            if not vis_dir:
                continue
            bgr = draw_boxes(np.ascontiguousarray(rgb[:, :, ::-1]), det.xyxy, det.cls,
                             detector.names, det.conf)
            if writer is None:
                out = Path(vis_dir) / f"{video.stem}.mp4"
                tmp = stack.enter_context(atomic_path(out))
                writer = cv2.VideoWriter(tmp, cv2.VideoWriter_fourcc(*"mp4v"), fps / stride,
                                         (bgr.shape[1], bgr.shape[0]))
                stack.callback(writer.release)     # released before the file is moved
                if not writer.isOpened():
                    raise StairlocError(f"{out}: OpenCV cannot write an mp4 video here")
            writer.write(bgr)
    write_json_atomic(json_out, {"weights": str(weights), "img": detector.input_size,
                                 "names": list(detector.names), "video": str(video),
                                 "fps": fps, "vid_stride": stride, "frames": records})
    return len(records), total
