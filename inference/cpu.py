"""The CPU this process runs on: its model and the vector extensions that pick the kernels.

onnxruntime chooses its int8 kernels by these extensions (VNNI or not decides whether u8s8
products can saturate), so the int8 self-check keys its verdict on them, and a benchmark's
machine record names them. Linux reads ``/proc/cpuinfo``; elsewhere only :mod:`platform` is known.
"""

from __future__ import annotations

import platform
from pathlib import Path

#: Extensions that decide which kernels numpy, OpenCV and onnxruntime run, by their
#: ``/proc/cpuinfo`` flag ("asimd" is ARM's NEON).
VECTOR_FLAGS = {"avx2": "AVX2", "fma": "FMA", "avx512f": "AVX-512", "avx512_vnni": "AVX-512 VNNI",
                "avx_vnni": "AVX-VNNI", "avx512_bf16": "AVX-512 BF16", "amx_tile": "AMX",
                "amx_int8": "AMX-INT8", "asimd": "NEON", "asimddp": "NEON dot product",
                "sve": "SVE"}


def read_cpuinfo(path: Path = Path("/proc/cpuinfo")) -> tuple[str | None, set[str]]:
    """(model name, flags) of the first CPU listed, or (None, empty) where unreadable.

    On x86 the model name gets the CPU's family and model numbers: a virtual machine often
    shows only "AMD EPYC" or "Intel Xeon Processor", and the numbers tell a Zen 2 from a
    Zen 3 or a Skylake from a Sapphire Rapids (e.g. ``AMD EPYC (family 23, model 49)``).
    """
    try:
        text = path.read_text()
    except OSError:
        return None, set()
    model, flags, family, number = None, set(), None, None
    for line in text.splitlines():
        key, _, value = line.partition(":")
        key = key.strip().lower()
        if key == "processor" and model is not None:
            break                                   # the first CPU's fields only
        if key in ("model name", "hardware", "cpu model") and model is None:
            model = value.strip()
        elif key in ("flags", "features") and not flags:
            flags = set(value.split())
        elif key == "cpu family" and family is None:
            family = value.strip()
        elif key == "model" and number is None:
            number = value.strip()
    if model is not None and family and number:
        model = f"{model} (family {family}, model {number})"
    return model, flags


def vector_extensions(flags: set[str]) -> list[str]:
    """The :data:`VECTOR_FLAGS` a CPU has, by their usual names."""
    return [name for flag, name in VECTOR_FLAGS.items() if flag in flags]


def cpu_signature() -> str:
    """``model | arch | extensions``: what makes one CPU's kernels differ from another's."""
    model, flags = read_cpuinfo()
    return " | ".join([model or platform.processor() or "unknown CPU", platform.machine(),
                       ",".join(vector_extensions(flags))])
