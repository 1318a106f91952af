"""Writing rendered frames: RGB-D files and truth, a YOLO detection dataset, line labels, PCD.

Layout under the output folder (N = zero-padded frame index)::

    intrinsics.yaml          fx fy cx cy width height (the stairloc / plain layout)
    rgb/N.png  depth/N.png   colour; depth as 16-bit PNG in millimetres (0 = no depth)
    gt/N.json                the truth record (see truth.py)
    lines/N.json             nosing segments visible in the image (line-model labels)
    pcd/N_camera.pcd         points in the camera frame (OpenCV optical), metres
    pcd/N_ground.pcd         the same points gravity-aligned: x right, y forward, z up, floor z = 0
    yolo/data.yaml, yolo/images/{train,val}/N.png, yolo/labels/{train,val}/N.txt
    index.json               what was rendered (config, seeds, counts), written last

Every file is written atomically.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from stairloc.data.synth.render import Frame
from stairloc.data.synth.truth import CLASS_NAMES
from stairloc.inference.clouds import pcd_bytes
from stairloc.inference.common.atomic import write_bytes_atomic, write_json_atomic
from stairloc.inference.geometry.camera import unproject
from stairloc.inference.visualize import encode_png


def depth_to_png_mm(depth_m: np.ndarray) -> bytes:
    """Float metres -> 16-bit PNG in millimetres (0 stays 0; clipped at 65.535 m)."""
    mm = np.clip(np.round(np.nan_to_num(depth_m) * 1000.0), 0, 65535).astype(np.uint16)
    return encode_png(mm)


def frame_points(frame: Frame) -> tuple[np.ndarray, np.ndarray]:
    """(camera-frame points, gravity-aligned points with the floor at z = 0) of the sensor depth."""
    v, u = np.nonzero(frame.depth > 0)
    cam = unproject(np.column_stack((u, v)), frame.depth[v, u], frame.intrinsics)
    world = cam @ frame.camera.world_R_camera.T + frame.camera.position
    world[:, :2] -= frame.camera.position[:2]            # below the camera, floor at z = 0
    return cam, world


def yolo_label(truth: dict[str, Any], width: int, height: int) -> str:
    """'class cx cy w h' (normalised) of the whole visible flight, or '' without one."""
    s = truth.get("stair")
    if not s or not s.get("bbox_xyxy"):
        return ""
    x0, y0, x1, y1 = s["bbox_xyxy"]
    if x1 - x0 < 2 or y1 - y0 < 2:
        return ""
    return (f"{s['class_id']} {(x0 + x1) / 2 / width:.6f} {(y0 + y1) / 2 / height:.6f} "
            f"{(x1 - x0) / width:.6f} {(y1 - y0) / height:.6f}\n")


class DatasetWriter:
    """Writes frames one by one, then the dataset files that describe them (:meth:`close`)."""

    def __init__(self, out: str | Path, val_fraction: float = 0.1, pcd: bool = True) -> None:
        self.out = Path(out)
        self.val_fraction = val_fraction
        self.pcd = pcd
        self.frames: list[dict[str, Any]] = []
        self.intrinsics: dict[str, Any] | None = None

    def write(self, index: int, frame: Frame, seed: int) -> None:
        name = f"{index:06d}"
        o = self.out
        rgb_png = encode_png(frame.rgb[:, :, ::-1])
        write_bytes_atomic(o / "rgb" / f"{name}.png", rgb_png)
        write_bytes_atomic(o / "depth" / f"{name}.png", depth_to_png_mm(frame.depth))
        truth = dict(frame.truth, frame=name, seed=seed)
        write_json_atomic(o / "gt" / f"{name}.json", truth)
        segs = [] if truth["stair"] is None else [
            n["segment_px"] for n in truth["stair"]["nosings"]
            if n["segment_px"] is not None and n["visible_fraction"] > 0]
        write_json_atomic(o / "lines" / f"{name}.json",
                          {"file": f"{name}.png", "kind": "stair nosings (visible parts)",
                           "segments_xyxy": segs})
        if self.pcd:
            cam, ground = frame_points(frame)
            write_bytes_atomic(o / "pcd" / f"{name}_camera.pcd", pcd_bytes(cam))
            write_bytes_atomic(o / "pcd" / f"{name}_ground.pcd", pcd_bytes(ground))
        split = "val" if (self.val_fraction > 0 and len(self.frames)
                          % max(1, round(1 / self.val_fraction)) == 0) else "train"
        write_bytes_atomic(o / "yolo" / "images" / split / f"{name}.png", rgb_png)
        write_bytes_atomic(o / "yolo" / "labels" / split / f"{name}.txt",
                           yolo_label(truth, frame.intrinsics.width,
                                      frame.intrinsics.height).encode())
        i = frame.intrinsics
        self.intrinsics = {"fx": i.fx, "fy": i.fy, "cx": i.cx, "cy": i.cy, "width": i.width,
                           "height": i.height}
        s = truth["stair"]
        self.frames.append({"frame": name, "seed": seed, "split": split,
                            "direction": s["direction"] if s else None,
                            "visible_nosings": s["n_visible_nosings"] if s else 0})

    def close(self, config: dict[str, Any]) -> Path:
        o = self.out
        if self.intrinsics is not None:
            write_bytes_atomic(o / "intrinsics.yaml", yaml.safe_dump(self.intrinsics).encode())
        write_bytes_atomic(o / "yolo" / "data.yaml", yaml.safe_dump({
            "path": str((o / "yolo").resolve()), "train": "images/train", "val": "images/val",
            "nc": len(CLASS_NAMES), "names": list(CLASS_NAMES)}, sort_keys=False).encode())
        return write_json_atomic(o / "index.json", {"config": json.loads(json.dumps(config)),
                                                    "frames": self.frames})
