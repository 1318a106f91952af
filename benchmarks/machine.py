"""What machine a benchmark ran on: CPU model, its vector extensions, cores and library versions.

A speed figure means little without the CPU it came from: the same bundle streams at very
different rates on an AVX-512 VNNI / AMX Xeon and an AVX2-only AMD EPYC, and onnxruntime picks
its int8 kernels by these extensions. Linux reads ``/proc/cpuinfo``; elsewhere the record holds
what :mod:`platform` knows.
"""

from __future__ import annotations

import os
import platform
from pathlib import Path
from typing import Any

#: Extensions that decide which kernels numpy, OpenCV and onnxruntime run, by their
#: ``/proc/cpuinfo`` flag ("asimd" is ARM's NEON).
VECTOR_FLAGS = {"avx2": "AVX2", "fma": "FMA", "avx512f": "AVX-512", "avx512_vnni": "AVX-512 VNNI",
                "avx_vnni": "AVX-VNNI", "avx512_bf16": "AVX-512 BF16", "amx_tile": "AMX",
                "amx_int8": "AMX-INT8", "asimd": "NEON", "asimddp": "NEON dot product",
                "sve": "SVE"}


def _cpuinfo(path: Path = Path("/proc/cpuinfo")) -> tuple[str | None, set[str]]:
    """(model name, flags) of the first CPU listed, or (None, empty) where unreadable."""
    try:
        text = path.read_text()
    except OSError:
        return None, set()
    model, flags = None, set()
    for line in text.splitlines():
        key, _, value = line.partition(":")
        key = key.strip().lower()
        if key in ("model name", "hardware", "cpu model") and model is None:
            model = value.strip()
        elif key in ("flags", "features") and not flags:
            flags = set(value.split())
    return model, flags


def vector_extensions(flags: set[str]) -> list[str]:
    """The :data:`VECTOR_FLAGS` a CPU has, by their usual names."""
    return [name for flag, name in VECTOR_FLAGS.items() if flag in flags]


def machine_record() -> dict[str, Any]:
    """CPU model, architecture, vector extensions, cores, and the versions that set the speed."""
    import numpy as np

    model, flags = _cpuinfo()
    record: dict[str, Any] = {
        "cpu": model or platform.processor() or platform.machine(),
        "arch": platform.machine(), "vector_extensions": vector_extensions(flags),
        "cores": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
        else os.cpu_count(),
        "python": platform.python_version(), "numpy": np.__version__}
    try:
        import onnxruntime

        record["onnxruntime"] = onnxruntime.__version__
    except ImportError:  # the renderer's benchmark needs no onnxruntime
        pass
    return record


def machine_line(record: dict[str, Any]) -> str:
    """One line for a table's heading: ``Intel(R) Xeon(R) ..., 2 cores, AVX2, AVX-512, ...``."""
    ext = ", ".join(record.get("vector_extensions") or []) or "no vector extensions known"
    return (f"{record['cpu']} ({record['arch']}), {record['cores']} cores; {ext}; onnxruntime "
            f"{record.get('onnxruntime', '-')}")
