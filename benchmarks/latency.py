"""``stairloc bench latency``: time per stage and end to end on 640x480 synthetic RGB-D frames.

For every precision the bundle has (or the given models) and every thread count: the pipeline
run frame after frame ("sequential"), and as a stream (``stairloc.inference.stream``: the
detector of frame t+2, the line model of t+1 and the geometry of t in three threads at once;
onnxruntime releases the GIL, so the stages share the cores). Stages: ``pre`` (input checks),
``detector`` and ``lines`` (each with its own pre/post-processing), ``geometry`` (from merging
collinear pieces to the estimate);
``networks`` is the time inside the two models (onnxruntime; OpenCV's LSD for that backend),
``pre_post`` everything else but geometry, and the
shares are those of each frame's processing time (the sum of its stages). The
stage times are medians of compute time per frame; ``latency_ms`` is the median time from a
frame entering to its result (in a stream: including the wait behind the frames before it).
``--repeat N`` runs each N times (modes interleaved) and reports the run of median frames/s
and the range over the N. ``--reference MLSD.pth`` adds the reference pipeline
(:mod:`stairloc.benchmarks.reference`: YOLOv5n 640 + M-LSD-tiny 512 in torch eager fp32, the same
config and geometry) as precision ``reference``, timed in the same run, and a table of each
run's frames/s over the reference's sequential frames/s at the same thread count.
"""

from __future__ import annotations

import dataclasses
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from stairloc import __version__
from stairloc.benchmarks.machine import machine_line, machine_record
from stairloc.inference.common.atomic import write_json_atomic


def _frames(n: int, seed: int):
    from stairloc.data.synth.render import render_scene
    from stairloc.data.synth.scene import load_synth_config, sample_scene

    out = []
    for k in range(n):
        cfg = load_synth_config("indoor" if k % 2 == 0 else "outdoor")
        f = render_scene(sample_scene(cfg, seed + k))
        out.append((f.rgb, f.depth, f.intrinsics))
    return out


def run_sequential(pipeline, frames, n: int) -> dict[str, Any]:
    """Detector, lines and geometry, frame after frame."""
    results = []
    t0 = time.perf_counter()
    for k in range(n):
        results.append(pipeline.localize(*frames[k % len(frames)]))
    return _summary(results, n / (time.perf_counter() - t0))


def run_stream(pipeline, frames, n: int) -> dict[str, Any]:
    """:func:`~stairloc.inference.stream.localize_stream`: detector of frame t+2, lines of
    t+1 and geometry of t at once, in three threads."""
    from stairloc.inference.stream import localize_stream

    t0 = time.perf_counter()
    results = list(localize_stream(pipeline, (frames[k % len(frames)] for k in range(n))))
    return _summary(results, n / (time.perf_counter() - t0))


def _summary(results: list, fps: float) -> dict[str, Any]:
    rows = [r.timings_ms for r in results]
    ms = {k: float(np.median([r.get(k, 0.0) for r in rows]))
          for k in ("pre", "detector", "lines", "geometry", "total")}
    ms["networks"] = float(np.median([sum(r.net_ms.values()) for r in results]))
    # Everything outside onnxruntime but the geometry: input checks, resizing, normalising,
    # decoding, NMS, merging segments.
    ms["pre_post"] = float(np.median([r["pre"] + r["detector"] + r["lines"]
                                      - sum(res.net_ms.values())
                                      for r, res in zip(rows, results, strict=True)]))
    latency = float(np.median([r.get("latency", r["total"]) for r in rows]))
    # Shares of each frame's own processing time (the sum of its stages): in a stream the
    # frames overlap, so the interval between results (1 / fps) is shorter than a frame's work.
    pre_post = [(r["pre"] + r["detector"] + r["lines"] - sum(res.net_ms.values())) / r["total"]
                for r, res in zip(rows, results, strict=True)]
    return {"fps": fps, "latency_ms": latency, "ms": ms,
            "pre_post_share": float(np.median(pre_post)),
            "geometry_share": float(np.median([r["geometry"] / r["total"] for r in rows]))}


def bundle_precisions(bundle: str | Path) -> list[str]:
    """The precisions a bundle's detector has, less fp16 where no GPU provider runs it."""
    import onnxruntime

    from stairloc.inference.bundle import PRECISIONS, read_manifest

    have = [p for p in PRECISIONS if p in read_manifest(bundle)["models"]["detector"]]
    gpu = any(p in onnxruntime.get_available_providers()
              for p in ("CUDAExecutionProvider", "TensorrtExecutionProvider"))
    return [p for p in have if p != "fp16" or gpu]


REFERENCE = "reference"


def pipeline_factory(bundle: str | Path | None = None, detector: str | Path | None = None,
                     lines: str | None = None, config: str | Path | None = None,
                     precisions: list[str] | None = None, reference: str | Path | None = None,
                     reference_detector: str | Path | None = None):
    """``(make_pipeline(precision, threads), precisions)`` for :func:`bench_latency`: the
    pipelines :meth:`Pipeline.open` gives (the default bundle where no model is named), and
    the precisions to time (default: every one the bundle has; fp32 without a bundle).
    ``reference``: M-LSD-tiny torch weights; adds :data:`REFERENCE`, the torch reference
    pipeline with the same config (``reference_detector``: its YOLOv5n checkpoint)."""
    from stairloc.inference.pipeline import Pipeline, chosen_bundle

    bundle = chosen_bundle(bundle, detector, lines)
    if precisions is None:
        precisions = bundle_precisions(bundle) if bundle else ["fp32"]
    if reference:
        precisions = [*precisions, REFERENCE]

    def make(precision: str, threads: int):
        if precision == REFERENCE:
            from stairloc.benchmarks.reference import reference_pipeline

            ours = make(precisions[0], threads)
            return reference_pipeline(reference, ours.config, threads, reference_detector)
        return Pipeline.open(bundle=bundle, detector=detector, lines=lines, config=config,
                             precision=precision if bundle else None, threads=threads)

    return make, precisions


def bench_latency(make_pipeline, precisions: list[str], threads: list[int], frames: int,
                  seed: int, modes: tuple[str, ...] = ("sequential", "stream"),
                  json_out: str | Path | None = None, repeat: int = 1, spin: bool = True
                  ) -> tuple[dict[str, Any], str]:
    """``make_pipeline(precision, threads)`` builds one pipeline per run. ``repeat``: each run
    that many times, the modes interleaved; reported is the run of median frames/s, with the
    frames/s of every repetition (``fps_runs``): on a shared machine they spread.
    ``spin=False``: idle onnxruntime threads sleep instead of spinning (``STAIRLOC_ORT_SPIN``,
    read when a session opens)."""
    if not spin:
        os.environ["STAIRLOC_ORT_SPIN"] = "0"
    scenes = _frames(min(frames, 6), seed)
    runs = []
    for precision in precisions:
        for n_threads in threads:
            pipeline = make_pipeline(precision, n_threads)
            # Every stage on every frame: the whole image where no region is found.
            pipeline.config = dataclasses.replace(pipeline.config, detector=dataclasses.replace(
                pipeline.config.detector, whole_image_on_miss=True))
            for k in range(2):  # warm-up: sessions, caches
                pipeline.localize(*scenes[k % len(scenes)])
            tries: dict[str, list[dict[str, Any]]] = {m: [] for m in modes}
            for _ in range(repeat):
                for mode in modes:
                    fn = run_sequential if mode == "sequential" else run_stream
                    tries[mode].append(fn(pipeline, scenes, frames))
            for mode in modes:
                ranked = sorted(tries[mode], key=lambda r: r["fps"])
                r = ranked[(len(ranked) - 1) // 2]
                runs.append({"precision": precision, "threads": n_threads, "mode": mode,
                             "lines": pipeline.lines.name,
                             "detector": pipeline.detector is not None, **r,
                             "fps_runs": [t["fps"] for t in tries[mode]]})
    record = {"runs": runs, "frames": frames, "repeat": repeat, "size": [640, 480],
              "machine": machine_record(), "stairloc": __version__}
    table = machine_line(record["machine"]) + "\n\n" + format_table(runs)
    if any(r["precision"] == REFERENCE for r in runs):
        record["speedup_vs_reference"] = speedups(runs)
        table += "\n\n" + format_speedups(record["speedup_vs_reference"])
    if json_out:
        write_json_atomic(json_out, record)
    return record, table


def speedups(runs: list[dict]) -> list[dict]:
    """Each run's frames/s over the reference pipeline's sequential frames/s at the same
    thread count (both from this one benchmark run)."""
    base = {r["threads"]: r["fps"] for r in runs
            if r["precision"] == REFERENCE and r["mode"] == "sequential"}
    return [{"precision": r["precision"], "threads": r["threads"], "mode": r["mode"],
             "fps": r["fps"], "reference_fps": base[r["threads"]],
             "speedup": r["fps"] / base[r["threads"]]}
            for r in runs if r["threads"] in base and base[r["threads"]] > 0]


def format_speedups(rows: list[dict]) -> str:
    lines = ["| precision | threads | mode | fps | reference fps (sequential) | speed-up |",
             "|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['precision']} | {r['threads']} | {r['mode']} | {r['fps']:.1f} | "
                     f"{r['reference_fps']:.1f} | {r['speedup']:.1f}x |")
    return "\n".join(lines)


def format_table(runs: list[dict]) -> str:
    head = ("| precision | threads | mode | lines | fps | fps range | latency ms | pre | detector "
            "| lines | geometry | networks | pre+post share | geometry share |")
    lines = [head, "|" + "---|" * 14]
    for r in runs:
        m, fps = r["ms"], r.get("fps_runs") or [r["fps"]]
        lines.append(f"| {r['precision']} | {r['threads']} | {r['mode']} | {r['lines']} | "
                     f"{r['fps']:.1f} | {min(fps):.1f}-{max(fps):.1f} | "
                     f"{r['latency_ms']:.1f} | {m['pre']:.1f} | "
                     f"{m['detector']:.1f} | {m['lines']:.1f} | {m['geometry']:.1f} | "
                     f"{m['networks']:.1f} | {100 * r['pre_post_share']:.0f}% | "
                     f"{100 * r['geometry_share']:.0f}% |")
    return "\n".join(lines)
