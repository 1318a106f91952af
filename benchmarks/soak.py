"""``stairloc bench soak``: the pipeline over many frames, its memory and latency over time.

A robot runs the pipeline for hours: memory that grows by a little every frame, or a cache that
slows every call, shows only after thousands of frames. The soak runs ``frames`` frames (a few
distinct synthetic RGB-D frames, cycled) through one pipeline, frame after frame, and records
the process's resident memory every ``sample_every`` frames and every frame's time.

Verdicts (the reliability issue's goals): memory growth below ``max_rss_growth`` (5 %) from the
end of the first window (allocators and caches settle during it) to the end; the median time
of the last window within ``max_latency_change`` (10 %) of the first window's; no result with a
non-finite number.
"""

from __future__ import annotations

import dataclasses
import math
import os
import resource
import time
from typing import Any

import numpy as np
from tqdm import tqdm

from stairloc import __version__
from stairloc.benchmarks.latency import _frames
from stairloc.benchmarks.machine import machine_line, machine_record
from stairloc.inference.common.atomic import write_json_atomic

MAX_RSS_GROWTH = 0.05
MAX_LATENCY_CHANGE = 0.10


def rss_mb() -> float:
    """This process's resident memory now (MiB): /proc/self/statm where there is one, else the
    peak so far (getrusage), which can only overstate growth."""
    try:
        with open("/proc/self/statm", "rb") as fh:
            pages = int(fh.read().split()[1])
        return pages * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError, IndexError):
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _all_finite(obj: Any) -> bool:
    if isinstance(obj, (float, np.floating)):
        return math.isfinite(float(obj))
    if isinstance(obj, np.ndarray):
        return bool(np.all(np.isfinite(obj))) if obj.dtype.kind == "f" else True
    if isinstance(obj, dict):
        return all(_all_finite(v) for v in obj.values())
    if isinstance(obj, (list, tuple)):
        return all(_all_finite(v) for v in obj)
    return True


def soak(pipeline, frames: list, n: int, window: int = 1000, sample_every: int = 100,
         progress: bool = True) -> dict[str, Any]:
    """Run ``n`` frames (``frames`` cycled: (rgb, depth, intrinsics) tuples) and return the
    record: memory samples, latency windows, the verdicts."""
    window = max(1, min(window, n // 2)) if n >= 2 else 1
    latencies = np.zeros(n)
    samples: list[tuple[int, float]] = [(0, rss_mb())]
    non_finite = reported = 0
    t_start = time.perf_counter()
    for k in tqdm(range(n), desc="soak", unit="frame", disable=None if progress else True):
        t = time.perf_counter()
        result = pipeline.localize(*frames[k % len(frames)])
        latencies[k] = (time.perf_counter() - t) * 1e3
        reported += result.detected
        # The raw estimate, not its JSON (which writes a non-finite number as null).
        raw = dataclasses.asdict(result.estimate) if result.estimate is not None else {}
        if not _all_finite(raw) or not _all_finite(result.timings_ms):
            non_finite += 1
        if (k + 1) % sample_every == 0 or k + 1 == n:
            samples.append((k + 1, rss_mb()))
    wall = time.perf_counter() - t_start
    settled = min(samples, key=lambda s: abs(s[0] - window))[1]
    final = samples[-1][1]
    growth = (final - settled) / settled if settled > 0 else 0.0
    first = float(np.median(latencies[:window]))
    last = float(np.median(latencies[-window:]))
    change = (last - first) / first if first > 0 else 0.0
    return {
        "frames": n, "distinct_frames": len(frames), "window": window, "wall_s": wall,
        "reported": reported, "non_finite_results": non_finite,
        "rss_mb": {"start": samples[0][1], "after_first_window": settled, "end": final,
                   "peak": max(s[1] for s in samples), "growth": growth,
                   "samples": [{"frame": f, "mb": m} for f, m in samples]},
        "latency_ms": {"first_window_median": first, "last_window_median": last,
                       "change": change, "p99": float(np.percentile(latencies, 99)),
                       "max": float(latencies.max())},
        "verdict": {"rss_growth_below_5pct": growth < MAX_RSS_GROWTH,
                    "latency_within_10pct": abs(change) <= MAX_LATENCY_CHANGE,
                    "all_results_finite": non_finite == 0},
    }


def format_soak(record: dict[str, Any]) -> str:
    r, lat = record["rss_mb"], record["latency_ms"]
    v = record["verdict"]

    def ok(flag: bool) -> str:
        return "yes" if flag else "NO"

    rows = [
        "| measure | value | goal | met |",
        "|---|---|---|---|",
        f"| frames ({record['distinct_frames']} distinct, cycled) | {record['frames']} | "
        f"10,000 | - |",
        f"| resident memory (MiB): start / after {record['window']} / end / peak | "
        f"{r['start']:.1f} / {r['after_first_window']:.1f} / {r['end']:.1f} / {r['peak']:.1f}"
        f" | - | - |",
        f"| memory growth after the first window | {100 * r['growth']:+.2f} % | < 5 % | "
        f"{ok(v['rss_growth_below_5pct'])} |",
        f"| median latency, first / last {record['window']} frames (ms) | "
        f"{lat['first_window_median']:.2f} / {lat['last_window_median']:.2f} "
        f"({100 * lat['change']:+.1f} %) | within 10 % | {ok(v['latency_within_10pct'])} |",
        f"| latency p99 / max (ms) | {lat['p99']:.1f} / {lat['max']:.1f} | - | - |",
        f"| results with a non-finite number | {record['non_finite_results']} | 0 | "
        f"{ok(v['all_results_finite'])} |",
    ]
    return "\n".join(rows) + f"\n\n{record.get('machine_line', '')}"


def bench_soak(pipeline, n: int, distinct: int = 8, seed: int = 0, window: int = 1000,
               sample_every: int = 100, json_out: str | None = None
               ) -> tuple[dict[str, Any], str]:
    """Render ``distinct`` frames, soak ``pipeline`` over ``n`` frames; (record, table)."""
    frames = _frames(distinct, seed)
    pipeline.localize(*frames[0])            # models loaded and warmed before the clock starts
    record = soak(pipeline, frames, n, window, sample_every)
    record.update({"models": pipeline.models_record(), "seed": seed,
                   "machine": machine_record()})
    record["machine_line"] = machine_line(record["machine"])
    record.update({"version": __version__})
    if json_out:
        write_json_atomic(json_out, record)
    return record, format_soak(record)
