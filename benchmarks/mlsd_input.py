"""``stairloc bench mlsd-input``: what a smaller M-LSD input keeps of the published 512's lines on
real photos, and what it costs.

A model exported with a dynamic size (``stairloc export mlsd --dynamic``, every bundle's) is run
on the true boxes of a YOLO dataset's photos (each box widened by ``detector.roi_margin`` and
cropped, as a detection's region is), once at 512 for every region (the reference: the
published operating point) and once per candidate: a fixed side, or ``region`` (the pipeline's
rule: the region at its own resolution within ``lines.mlsd.min_input_size`` ..
``input_size``). Scored per candidate: of the points every 4 px along the reference's segments
longer than a quarter of the crop's larger side, the share within 3 px (and 5 degrees) of a
segment the candidate found (:func:`~stairloc.inference.parity.line_coverage`), and the
network's median time per crop (ms, this machine, one intra-op thread).

Photos, not renders: a render's clean edges survive any input size, so only real pictures can
tell what detail a smaller input loses.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from stairloc.inference.common.errors import InputError
from stairloc.inference.lines.mlsd import MLSDDecodeConfig, MLSDOnnxLineDetector
from stairloc.inference.parity import line_coverage

#: Reference segments counted: longer than this share of the crop's larger side (nosings span
#: most of a stair's box; short texture lines are not what the geometry needs).
LONG_SHARE = 0.25
TOLERANCE_PX = 3.0


def true_box_crops(data_yaml: str | Path, split: str, images: int) -> list[np.ndarray]:
    """RGB crops of the first ``images`` photos' true boxes, widened as the pipeline widens a
    detection (``detector.roi_margin``)."""
    from stairloc.data.yolo_dataset import check_split, load_data_yaml
    from stairloc.inference.config import PipelineConfig
    from stairloc.inference.pipeline import box_to_roi

    margin = PipelineConfig().detector.roi_margin

    items, _ = check_split(load_data_yaml(data_yaml), split)
    crops = []
    for item in items[:images]:
        bgr = cv2.imread(str(item.path), cv2.IMREAD_COLOR)
        if bgr is None:
            continue
        h, w = bgr.shape[:2]
        for _, cx, cy, bw, bh in item.boxes:
            roi = box_to_roi([(cx - bw / 2) * w, (cy - bh / 2) * h, (cx + bw / 2) * w,
                              (cy + bh / 2) * h], margin, w, h)
            if roi is not None and roi[2] - roi[0] >= 16 and roi[3] - roi[1] >= 16:
                x0, y0, x1, y1 = roi
                crops.append(np.ascontiguousarray(bgr[y0:y1, x0:x1, ::-1]))
    if not crops:
        raise InputError(f"{data_yaml}: no usable boxes in the first {images} images of "
                         f"split {split!r}")
    return crops


def _detector(model: str | Path, cfg: MLSDDecodeConfig) -> MLSDOnnxLineDetector:
    return MLSDOnnxLineDetector(model, cfg, threads=1)


def bench_mlsd_input(model: str | Path, crops: list[np.ndarray],
                     candidates: list[str]) -> dict[str, Any]:
    """Coverage of the 512 reference's long lines and ms per crop for each candidate ('region'
    or a side in pixels)."""
    base = MLSDDecodeConfig()
    reference = _detector(model, MLSDDecodeConfig(input_size=512, min_input_size=512))
    if not reference.dynamic:
        raise InputError(f"{model}: exported at a fixed size; give a model exported with "
                         "stairloc export mlsd --dynamic")
    refs = []
    for crop in crops:
        seg = reference.detect(crop).xyxy
        length = np.hypot(seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1])
        refs.append(seg[length > LONG_SHARE * max(crop.shape[:2])])
    rows = []
    for name in candidates:
        if name == "region":
            det = _detector(model, base)
        else:
            side = int(name)
            if side <= 0 or side % 32:
                raise InputError(f"--sizes: expected 'region' or multiples of 32, got {name!r}")
            det = _detector(model, MLSDDecodeConfig(input_size=side, min_input_size=side))
        points = covered = 0
        times, sides = [], []
        for crop, ref in zip(crops, refs, strict=True):
            t = time.perf_counter()
            got = det.detect(crop).xyxy
            times.append((time.perf_counter() - t) * 1e3)
            sides.append(det.input_side(crop.shape[1], crop.shape[0]))
            n, k = line_coverage(ref, got, TOLERANCE_PX)
            points, covered = points + n, covered + k
        rows.append({"input": name, "coverage": covered / max(points, 1),
                     "reference_points": points, "ms_median": float(np.median(times)),
                     "input_side_median": float(np.median(sides))})
    return {"crops": len(crops), "rows": rows, "long_share": LONG_SHARE,
            "tolerance_px": TOLERANCE_PX}


def format_table(record: dict[str, Any]) -> str:
    lines = [f"{record['crops']} true-box crops; reference: 512 for every region",
             "", "| input | long lines of 512 kept | median input side | ms per crop |",
             "|---|---|---|---|"]
    for r in record["rows"]:
        lines.append(f"| {r['input']} | {100 * r['coverage']:.1f}% | "
                     f"{r['input_side_median']:.0f} | {r['ms_median']:.1f} |")
    return "\n".join(lines)
