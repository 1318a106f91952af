"""Export a torch module to one self-contained ONNX file with metadata, written atomically.

torch 2.14's default (dynamo) exporter stores weights as external data unless told otherwise;
the robot gets a single file, so weights are always embedded, and the file is checked for any
external reference before it replaces the target.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from stairloc.inference.common.atomic import write_bytes_atomic
from stairloc.inference.common.errors import StairlocError

log = logging.getLogger(__name__)

#: The lowest opset the exported models use (onnxruntime >= 1.17 runs it).
OPSET = 18


def export_onnx(model, example: np.ndarray, *, input_name: str, output_name: str,
                metadata: dict[str, str], dynamic_batch: bool = True,
                dynamic_size_multiple: int | None = None, opset: int = OPSET) -> bytes:
    """Export ``model`` (eval mode, CPU) for input like ``example`` (B, C, H, W) float32.
    ``dynamic_size_multiple``: also let H and W vary, in multiples of it (a network's stride).

    Returns the serialized, checked model with ``metadata`` in its ``metadata_props``; the caller
    verifies it and writes it with :func:`write_model`.
    """
    import onnx
    import torch

    model = model.eval().cpu()
    x = torch.from_numpy(np.ascontiguousarray(example, dtype=np.float32))
    dims: dict[int, object] = {}
    if dynamic_batch:
        dims[0] = torch.export.Dim("batch", min=1, max=1024)
    if dynamic_size_multiple:
        k = dynamic_size_multiple
        dims[2] = k * torch.export.Dim("h_cells", min=1, max=4096 // k)
        dims[3] = k * torch.export.Dim("w_cells", min=1, max=4096 // k)
    dynamic = {"x": dims} if dims else None

    class _Wrapped(torch.nn.Module):  # names the forward argument "x" for dynamic_shapes
        def __init__(self, inner: torch.nn.Module) -> None:
            super().__init__()
            self.inner = inner

        def forward(self, x: torch.Tensor) -> torch.Tensor:
            return self.inner(x)

    with torch.no_grad():
        program = torch.onnx.export(
            _Wrapped(model).eval(), (x,), None, dynamo=True, external_data=False,
            input_names=[input_name], output_names=[output_name], opset_version=opset,
            dynamic_shapes=dynamic, optimize=True, verbose=False)
    proto = program.model_proto
    for tensor in proto.graph.initializer:
        if tensor.data_location == onnx.TensorProto.EXTERNAL:
            raise StairlocError(f"exporter left weight {tensor.name} as external data")
    del proto.metadata_props[:]
    for key, value in metadata.items():
        entry = proto.metadata_props.add()
        entry.key, entry.value = key, str(value)
    onnx.checker.check_model(proto)
    return proto.SerializeToString()


def write_model(out: str | Path, model_bytes: bytes) -> Path:
    """Write a serialized model atomically."""
    out = write_bytes_atomic(out, model_bytes)
    log.info("wrote %s (%.1f MB)", out, out.stat().st_size / 1e6)
    return out
