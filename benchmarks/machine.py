"""What machine a benchmark ran on: CPU model, its vector extensions, cores and library versions.

A speed figure means little without the CPU it came from: the same bundle streams at very
different rates on an AVX-512 VNNI / AMX Xeon and an AVX2-only AMD EPYC, and onnxruntime picks
its int8 kernels by these extensions. Linux reads ``/proc/cpuinfo``; elsewhere the record holds
what :mod:`platform` knows.
"""

from __future__ import annotations

import os
import platform
from typing import Any

from stairloc.inference.cpu import read_cpuinfo, vector_extensions


def machine_record() -> dict[str, Any]:
    """CPU model, architecture, vector extensions, cores, and the versions that set the speed."""
    import numpy as np

    model, flags = read_cpuinfo()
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
