"""``stairloc bench synth``: how fast the synthetic-scene renderer draws 640x480 RGB-D frames."""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from stairloc import __version__
from stairloc.benchmarks.machine import machine_record
from stairloc.data.synth.render import render_scene
from stairloc.data.synth.scene import load_synth_config, sample_scene
from stairloc.inference.common.atomic import write_json_atomic


def bench_render(configs: tuple[str, ...], frames: int, seed: int = 0,
                 json_out: str | Path | None = None, sensor: str | None = None
                 ) -> tuple[dict[str, Any], str]:
    """Render ``frames`` scenes per config (after one warm-up frame); times per stage.
    ``sensor``: the depth sensor model instead of the configs' own."""
    runs = []
    for name in configs:
        cfg = load_synth_config(name, sensor)
        render_scene(sample_scene(cfg, seed + frames))                # warm-up (imports, caches)
        draw, render = [], []
        for k in range(frames):
            t0 = time.perf_counter()
            scene = sample_scene(cfg, seed + k)
            t1 = time.perf_counter()
            render_scene(scene)
            t2 = time.perf_counter()
            draw.append(t1 - t0)
            render.append(t2 - t1)
        total = np.add(draw, render)
        i = cfg.camera_intrinsics
        runs.append({"config": name, "sensor": cfg.sensor.model, "frames": frames,
                     "size": [i.width, i.height],
                     "ms_draw": 1e3 * float(np.mean(draw)),
                     "ms_render": 1e3 * float(np.mean(render)),
                     "ms_per_frame": 1e3 * float(np.mean(total)),
                     "ms_p90": 1e3 * float(np.percentile(total, 90)),
                     "fps": float(1.0 / np.mean(total))})
    affinity = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None
    record = {"runs": runs, "cores_allowed": affinity, "version": __version__,
              "machine": machine_record()}
    lines = ["| config | sensor | size | frames | draw ms | render ms | ms/frame | p90 ms | "
             "frames/s |", "|---|---|---|---|---|---|---|---|---|"]
    for r in runs:
        lines.append(f"| {r['config']} | {r['sensor']} | {r['size'][0]}x{r['size'][1]} | "
                     f"{r['frames']} | "
                     f"{r['ms_draw']:.1f} | {r['ms_render']:.0f} | {r['ms_per_frame']:.0f} | "
                     f"{r['ms_p90']:.0f} | {r['fps']:.2f} |")
    lines.append(f"\nCores allowed to this process: {affinity}.")
    if json_out:
        write_json_atomic(json_out, record)
    return record, "\n".join(lines)
