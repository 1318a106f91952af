"""Opening ONNX models with onnxruntime, with one-line errors for files that are not models."""

from __future__ import annotations

import os
from pathlib import Path

import onnxruntime as ort

from stairloc.inference.common.errors import ModelFormatError


def open_session(source: str | Path | bytes, what: str, threads: int | None = None,
                 providers: list[str] | None = None) -> ort.InferenceSession:
    """An onnxruntime session of a model file or serialized model (``what`` names the expected
    model in errors). ``threads`` sets intra-op threads (None: one per core).
    ``STAIRLOC_ORT_SPIN=0`` stops idle worker threads from spinning (two models sharing few
    cores); providers default to ``STAIRLOC_ORT_PROVIDERS`` (comma list) or the CPU."""
    path = "<in-memory model>" if isinstance(source, bytes) else Path(source)
    if isinstance(path, Path) and not path.is_file():
        raise ModelFormatError(f"{path}: no such file (expected {what} ONNX model)")
    opts = ort.SessionOptions()
    opts.log_severity_level = 3
    if threads is not None:
        opts.intra_op_num_threads = int(threads)
        opts.inter_op_num_threads = 1
    spin = os.environ.get("STAIRLOC_ORT_SPIN")
    if spin in ("0", "1"):
        opts.add_session_config_entry("session.intra_op.allow_spinning", spin)
    if providers is None and os.environ.get("STAIRLOC_ORT_PROVIDERS"):
        providers = os.environ["STAIRLOC_ORT_PROVIDERS"].split(",")
    try:
        model = source if isinstance(source, bytes) else str(path)
        return ort.InferenceSession(model, sess_options=opts,
                                    providers=providers or ["CPUExecutionProvider"])
    except Exception as exc:  # onnxruntime raises its own exception types per failure
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ModelFormatError(f"{path}: cannot be loaded as {what} ONNX model ({first})") from None


def metadata(session: ort.InferenceSession) -> dict[str, str]:
    """The model's custom metadata (``metadata_props``) as a dict of strings."""
    return dict(session.get_modelmeta().custom_metadata_map or {})


def static_dim(dim: object) -> int | None:
    """A tensor dimension as an int, or None when it is symbolic (dynamic)."""
    return dim if isinstance(dim, int) and dim > 0 else None
