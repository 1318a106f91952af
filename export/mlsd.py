"""``stairloc export mlsd``: the official M-LSD-tiny weights as one ONNX file for the robot."""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stairloc.export.onnx_file import export_onnx, write_model
from stairloc.inference.common.errors import InputError, StairlocError
from stairloc.inference.lines.mlsd import MLSDOnnxLineDetector, mlsd_decode, mlsd_preprocess

log = logging.getLogger(__name__)

#: onnxruntime must match torch to this fraction of the output's largest magnitude. The raw maps
#: reach |113| (displacements of background cells), where float32 rounding alone, different
#: summation orders in the two runtimes' convolutions, moves values by ~1e-3 (torch fp32 differs
#: from torch fp64 by 1.6e-3 there), so an absolute 1e-4 cannot be met by any second runtime.
RELATIVE_TOLERANCE = 1e-4


@dataclass(frozen=True)
class MLSDExportReport:
    """What the export measured: onnxruntime against torch on the same random input."""

    path: Path
    input_size: int
    max_abs_diff: float
    max_abs_diff_center: float     # map 0, the line-centre logits that pick the segments
    relative_diff: float           # max_abs_diff / max |torch output|
    segments_torch: int
    segments_onnx: int
    max_endpoint_diff_px: float


def _stripes(size: int) -> np.ndarray:
    """A deterministic RGB picture of slanted bands with noise (a stair-like test pattern).

    The noise matters: in a perfectly flat image, neighbouring centre scores tie and the 3x3 peak
    test then depends on the last bit of each runtime's arithmetic.
    """
    rng = np.random.default_rng(1)
    v, u = np.mgrid[0:size, 0:size].astype(np.float64)
    band = np.floor((v + 0.15 * u) / (size / 9.0))
    img = 70.0 + 25.0 * (band % 4)[..., None] + rng.normal(0, 6, (size, size, 3))
    return np.clip(img, 0, 255).astype(np.uint8)


def export_mlsd(weights: str | Path, out: str | Path, input_size: int = 512,
                seed: int = 0, dynamic: bool = False) -> MLSDExportReport:
    """Load ``weights`` strictly, export, verify onnxruntime against torch, then write ``out``.
    ``dynamic``: the model takes any multiple of 32 (verified at ``input_size``); the pipeline
    then sizes its input per region (``lines.mlsd.min_input_size`` .. ``input_size``).

    Nothing is written when the weights do not load or the parity check fails.
    """
    blob, report = build_mlsd_onnx(weights, input_size, seed, out, dynamic)
    write_model(out, blob)
    return report


def build_mlsd_onnx(weights: str | Path, input_size: int = 512, seed: int = 0,
                    out: str | Path = "mlsd.onnx", dynamic: bool = False
                    ) -> tuple[bytes, MLSDExportReport]:
    """The verified ONNX bytes of the official weights and the parity report (nothing written;
    ``out`` only names the file in messages). ``dynamic``: batch, height and width vary (any
    multiple of 32); checked at ``input_size``."""
    import torch

    from stairloc import __version__
    from stairloc.training.mlsd import load_mlsd_tiny

    if input_size <= 0 or input_size % 32:
        raise InputError(f"--img: expected a positive multiple of 32, got {input_size}")
    model = load_mlsd_tiny(weights)
    x = np.random.default_rng(seed).uniform(-1, 1, (1, 4, input_size, input_size))
    x = x.astype(np.float32)
    metadata = {
        "stairloc_model": "mlsd_tiny",
        "input_size": "dynamic" if dynamic else str(input_size),
        "input_format": "RGB resized to SxS (INTER_AREA), 4th channel of ones, x/127.5-1, NCHW",
        "output_format": "9 tri-point maps at S/2: centre logit, dx_start, dy_start, dx_end, "
                         "dy_end",
        "source_weights": Path(weights).name,
        "license": "Apache-2.0 (M-LSD, NAVER Corp.)",
        "stairloc_version": __version__,
    }
    blob = export_onnx(model, x, input_name="image", output_name="tp_maps", metadata=metadata,
                       dynamic_size_multiple=32 if dynamic else None)
    # Two checks: a random input (raw maps) and a drawn picture of stripes (decoded segments).
    x = np.concatenate([x, mlsd_preprocess(_stripes(input_size), input_size)])
    with torch.no_grad():
        ref = model(torch.from_numpy(x)).numpy()
    got = MLSDOnnxLineDetector(blob).raw(x)  # a dynamic model: at input_size, as torch
    diff = np.abs(got - ref)
    size = (input_size, input_size)
    seg_ref, seg_got = mlsd_decode(ref[1], size), mlsd_decode(got[1], size)
    end_diff = (float(np.abs(seg_ref.xyxy - seg_got.xyxy).max())
                if len(seg_ref) == len(seg_got) and len(seg_ref) else 0.0)
    report = MLSDExportReport(Path(out), input_size, float(diff.max()), float(diff[:, 0].max()),
                              float(diff.max() / max(float(np.abs(ref).max()), 1e-12)),
                              len(seg_ref), len(seg_got), end_diff)
    log.info("onnxruntime vs torch: max abs diff %.2e (%.1e of the output range), centre map "
             "%.2e; %d vs %d segments", report.max_abs_diff, report.relative_diff,
             report.max_abs_diff_center, report.segments_torch, report.segments_onnx)
    if report.relative_diff > RELATIVE_TOLERANCE or len(seg_ref) != len(seg_got):
        raise StairlocError(f"{out}: not written: onnxruntime output differs from torch "
                            f"({report.max_abs_diff:.2e} max abs, {report.relative_diff:.1e} "
                            f"relative; {len(seg_ref)} vs {len(seg_got)} segments)")
    return blob, report
