"""``stairloc bench latency``: time per stage and end to end on 640x480 synthetic RGB-D frames.

For every precision the bundle has (or the given models) and every thread count: the pipeline
run frame after frame ("sequential"), and with the detector of frame t+1 running in a second
thread while lines and geometry of frame t run ("overlapped"; onnxruntime releases the GIL, so
the two networks share the cores). Stages: ``pre`` (input checks, depth mask), ``detector`` and
``lines`` (each with its own pre/post-processing), ``geometry``; ``networks`` is the time inside
onnxruntime, ``pre_post`` everything else but geometry.
"""

from __future__ import annotations

import os
import platform
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from stairloc import __version__
from stairloc.inference.atomic import write_json_atomic


def _frames(n: int, seed: int):
    from stairloc.data.synth.render import render_scene
    from stairloc.data.synth.scene import load_synth_config, sample_scene

    out = []
    for k in range(n):
        cfg = load_synth_config("indoor" if k % 2 == 0 else "outdoor")
        f = render_scene(sample_scene(cfg, seed + k))
        out.append((f.rgb, f.depth, f.intrinsics))
    return out


def _detect(pipeline, rgb: np.ndarray):
    t = time.perf_counter()
    roi, _ = pipeline._detect_roi(rgb)
    return roi, (time.perf_counter() - t) * 1e3, getattr(pipeline.detector, "last_net_ms", 0.0)


def _rest(pipeline, frame, roi, det_ms: float, det_net: float, rows: list, nets: list) -> None:
    """Lines and geometry of one frame in ``roi`` (the whole image when the detector found
    nothing: the benchmark times the full cascade every frame, the worst case)."""
    rgb, depth, intr = frame
    if roi is None:
        h, w = depth.shape
        roi = (0, 0, w, h)
    res = pipeline.localize(rgb, depth, intr, roi=roi)
    timings = dict(res.timings_ms)
    timings["detector"] = det_ms
    timings["total"] = timings["total"] + det_ms
    rows.append(timings)
    nets.append((det_net, getattr(pipeline.lines, "last_net_ms", 0.0)))


def run_sequential(pipeline, frames, n: int) -> dict[str, Any]:
    """Detector, then lines and geometry, frame after frame."""
    rows, nets = [], []
    t0 = time.perf_counter()
    for k in range(n):
        frame = frames[k % len(frames)]
        roi, det_ms, det_net = _detect(pipeline, frame[0]) if pipeline.detector else \
            (None, 0.0, 0.0)
        _rest(pipeline, frame, roi, det_ms, det_net, rows, nets)
    return _summary(rows, nets, n / (time.perf_counter() - t0))


def run_overlapped(pipeline, frames, n: int) -> dict[str, Any]:
    """Detector of the next frame in a worker thread while this frame's lines + geometry run."""
    rows, nets = [], []
    with ThreadPoolExecutor(max_workers=1) as pool:
        t0 = time.perf_counter()
        pending = pool.submit(_detect, pipeline, frames[0][0])
        for k in range(n):
            roi, det_ms, det_net = pending.result()
            if k + 1 < n:
                pending = pool.submit(_detect, pipeline, frames[(k + 1) % len(frames)][0])
            _rest(pipeline, frames[k % len(frames)], roi, det_ms, det_net, rows, nets)
        wall = time.perf_counter() - t0
    return _summary(rows, nets, n / wall)


def _summary(rows: list[dict], nets: list[tuple[float, float]], fps: float) -> dict[str, Any]:
    ms = {k: float(np.median([r.get(k, 0.0) for r in rows]))
          for k in ("pre", "detector", "lines", "geometry", "total")}
    net = float(np.median([a + b for a, b in nets]))
    ms["networks"] = net
    ms["pre_post"] = max(0.0, ms["pre"] + ms["detector"] + ms["lines"] - net)
    return {"fps": fps, "latency_ms": ms["total"], "ms": ms,
            "pre_post_share": ms["pre_post"] / max(1000.0 / fps, 1e-9)}


def bench_latency(make_pipeline, precisions: list[str], threads: list[int], frames: int,
                  seed: int, modes: tuple[str, ...] = ("sequential", "overlapped"),
                  json_out: str | Path | None = None) -> tuple[dict[str, Any], str]:
    """``make_pipeline(precision, threads)`` builds one pipeline per run."""
    scenes = _frames(min(frames, 6), seed)
    runs = []
    for precision in precisions:
        for n_threads in threads:
            pipeline = make_pipeline(precision, n_threads)
            for k in range(2):  # warm-up: sessions, caches
                pipeline.localize(*scenes[k % len(scenes)])
            for mode in modes:
                if mode == "overlapped" and pipeline.detector is None:
                    continue
                fn = run_sequential if mode == "sequential" else run_overlapped
                r = fn(pipeline, scenes, frames)
                runs.append({"precision": precision, "threads": n_threads, "mode": mode,
                             "lines": pipeline.lines.name,
                             "detector": pipeline.detector is not None, **r})
    record = {"runs": runs, "frames": frames, "size": [640, 480],
              "machine": {"cpu": platform.processor() or platform.machine(),
                          "cores": os.cpu_count(), "python": platform.python_version(),
                          "onnxruntime": _ort_version(), "stairloc": __version__}}
    table = format_table(runs)
    if json_out:
        write_json_atomic(json_out, record)
    return record, table


def _ort_version() -> str:
    import onnxruntime

    return onnxruntime.__version__


def format_table(runs: list[dict]) -> str:
    head = ("| precision | threads | mode | lines | fps | latency ms | pre | detector | lines "
            "| geometry | networks | pre+post share |")
    lines = [head, "|" + "---|" * 12]
    for r in runs:
        m = r["ms"]
        lines.append(f"| {r['precision']} | {r['threads']} | {r['mode']} | {r['lines']} | "
                     f"{r['fps']:.1f} | {r['latency_ms']:.1f} | {m['pre']:.1f} | "
                     f"{m['detector']:.1f} | {m['lines']:.1f} | {m['geometry']:.1f} | "
                     f"{m['networks']:.1f} | {100 * r['pre_post_share']:.0f}% |")
    return "\n".join(lines)
