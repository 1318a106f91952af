"""ONNX graph simplification, int8 static quantisation and fp16 conversion (onnxruntime tools).

- ``simplify``: onnxruntime's pre-processing (symbolic shape inference, basic graph optimisations
  that hold on every machine: constant folding, redundant node elimination).
- ``quantize_int8``: static QDQ quantisation calibrated on given inputs; weights int8 per output
  channel in 7 bits (``reduce_range``), activations uint8: the u8s8 layout that onnxruntime's
  int8 kernels run on every x86 CPU. On AVX2 without VNNI those kernels add two u8 x s8
  products into an int16 that saturates past 32767 (255 x 127 x 2 = 64770); with 7-bit weights
  the pair stays below it (255 x 64 x 2 = 32640), so int8 means the same on AVX2 as on AVX-512
  VNNI and AMX. Measured on the default detector (Xeon, AVX-512 VNNI): 46 of 47 fp32
  detections kept (8-bit weights, same calibration: 44), the same 8.1 ms at 1 thread; u8u8, the
  other way round the saturation, took 14.0 ms.
- ``to_fp16``: weights and activations in float16 with float32 inputs and outputs, for GPU
  execution providers (on a CPU it is slower than fp32).
"""

from __future__ import annotations

import contextlib
import logging
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

log = logging.getLogger(__name__)


def simplify(model: bytes) -> bytes:
    """The model after onnxruntime's portable pre-processing (shape inference, folding)."""
    from onnxruntime.quantization import quant_pre_process

    with tempfile.TemporaryDirectory() as tmp:
        src, dst = Path(tmp) / "in.onnx", Path(tmp) / "out.onnx"
        src.write_bytes(model)
        quant_pre_process(str(src), str(dst), skip_symbolic_shape=True)
        return _keep_metadata(model, dst.read_bytes())


def _keep_metadata(original: bytes, new: bytes) -> bytes:
    import onnx

    a, b = onnx.load_from_string(original), onnx.load_from_string(new)
    del b.metadata_props[:]
    for p in a.metadata_props:
        b.metadata_props.add(key=p.key, value=p.value)
    return b.SerializeToString()


def quantize_int8(model: bytes, input_name: str, calibration: Sequence[np.ndarray],
                  float_head_convs: int = 1) -> bytes:
    """Static int8 quantisation. ``calibration``: inputs (1, C, H, W) float32 as the runtime
    makes them. The last ``float_head_convs`` convolutions and every node after the first of them
    stay in float: the output heads (a detector's three 1x1 convs and box decoding, M-LSD's last
    conv and maps) carry scores and pixel offsets in one tensor, which 8 bits cannot hold (whole
    models quantised here lost their detections and doubled M-LSD's segment counts)."""
    import onnx
    from onnxruntime.quantization import (
        CalibrationDataReader,
        QuantFormat,
        QuantType,
        quantize_static,
    )

    class _Reader(CalibrationDataReader):
        def __init__(self) -> None:
            self._it = iter([{input_name: x} for x in calibration])

        def get_next(self):
            return next(self._it, None)

    proto = onnx.load_from_string(model)
    names = [n.name for n in proto.graph.node]
    convs = [i for i, n in enumerate(proto.graph.node) if n.op_type == "Conv"]
    exclude = names[convs[-float_head_convs]:] if len(convs) > float_head_convs else []
    with tempfile.TemporaryDirectory() as tmp:
        src, dst = Path(tmp) / "fp32.onnx", Path(tmp) / "int8.onnx"
        src.write_bytes(model)
        with _quiet_preprocessing_advice():
            quantize_static(str(src), str(dst), _Reader(), quant_format=QuantFormat.QDQ,
                            per_channel=True, reduce_range=True,
                            activation_type=QuantType.QUInt8, weight_type=QuantType.QInt8,
                            nodes_to_exclude=exclude or None,
                            extra_options={"ActivationSymmetric": False})
        out = dst.read_bytes()
    return _with_precision(_keep_metadata(model, out), "int8",
                           {"int8_weights": "s8 per channel, 7-bit range (reduce_range)"})


class _DropAdvice(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        return "consider" not in record.getMessage().lower() or \
            "pre-processing" not in record.getMessage().lower()


@contextlib.contextmanager
def _quiet_preprocessing_advice():
    """onnxruntime's quantiser logs "Please consider to run pre-processing before quantization"
    on the root logger, twice per model, as advice on every call. Here the int8 model's parity
    with fp32 is measured and reported instead, so the advice is dropped while the quantiser
    runs; every other record is kept."""
    root = logging.getLogger()
    flt = _DropAdvice()
    root.addFilter(flt)
    handlers = list(root.handlers)
    for h in handlers:
        h.addFilter(flt)
    try:
        yield
    finally:
        root.removeFilter(flt)
        for h in handlers:
            h.removeFilter(flt)


def to_fp16(model: bytes) -> bytes:
    """float16 weights and activations, float32 inputs and outputs."""
    import onnx
    from onnxruntime.transformers.float16 import convert_float_to_float16

    proto = convert_float_to_float16(onnx.load_from_string(model), keep_io_types=True)
    return _with_precision(_keep_metadata(model, proto.SerializeToString()), "fp16")


def _with_precision(model: bytes, precision: str, extra: dict[str, str] | None = None) -> bytes:
    import onnx

    proto = onnx.load_from_string(model)
    for key, value in {"precision": precision, **(extra or {})}.items():
        for p in proto.metadata_props:
            if p.key == key:
                p.value = value
                break
        else:
            proto.metadata_props.add(key=key, value=value)
    return proto.SerializeToString()
