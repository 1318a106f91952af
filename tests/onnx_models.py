"""Tiny ONNX models built in the tests (with the onnx package): fixed outputs for runtimes."""

from __future__ import annotations

import json

import numpy as np


def constant_output_model(input_shape: tuple[int, ...], output: np.ndarray,
                          metadata: dict[str, str] | None = None) -> bytes:
    """A model with one float input of ``input_shape`` whose output is always ``output``.

    The output still depends on the input (times zero), so onnxruntime keeps the input.
    """
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    const = numpy_helper.from_array(output.astype(np.float32), "const")
    zero = numpy_helper.from_array(np.zeros((), np.float32), "zero")
    nodes = [
        helper.make_node("ReduceMean", ["x"], ["m"], keepdims=0),
        helper.make_node("Mul", ["m", "zero"], ["z"]),
        helper.make_node("Add", ["const", "z"], ["y"]),
    ]
    graph = helper.make_graph(
        nodes, "constant",
        [helper.make_tensor_value_info("x", TensorProto.FLOAT, list(input_shape))],
        [helper.make_tensor_value_info("y", TensorProto.FLOAT, list(output.shape))],
        initializer=[const, zero])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 18)])
    model.ir_version = 9
    for k, v in (metadata or {}).items():
        p = model.metadata_props.add()
        p.key, p.value = k, v
    onnx.checker.check_model(model)
    return model.SerializeToString()


def yolo_rows(boxes_cxcywh: list[tuple[float, float, float, float]], obj: list[float],
              cls: list[int], nc: int, n_rows: int = 50) -> np.ndarray:
    """(1, n_rows, 5 + nc) YOLOv5 output rows: the given boxes, then empty rows."""
    out = np.zeros((1, n_rows, 5 + nc), np.float32)
    for i, (b, o, c) in enumerate(zip(boxes_cxcywh, obj, cls, strict=True)):
        out[0, i, :4] = b
        out[0, i, 4] = o
        out[0, i, 5 + c] = 1.0
    return out


def names_metadata(names: list[str], imgsz: int) -> dict[str, str]:
    return {"names": json.dumps(names), "imgsz": str(imgsz)}
