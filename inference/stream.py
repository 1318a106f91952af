"""Localize a stream of RGB-D frames with the cascade's stages overlapped across frames.

On a robot the frames come one after another, and the two networks and the geometry of one
frame depend on each other only in order. So while the geometry of frame t runs (numpy, on the
calling thread), the line model works on frame t+1 and the detector on frame t+2, each in its
own thread (the input checks and the line model's input run with the detector, its decoding
with the geometry: the line model is the slowest stage, so its thread runs the network only):
onnxruntime and most numpy kernels release the GIL, so the stages share the cores.
Results come back in input order; at most ``in_flight`` frames are inside at once, which bounds
the added latency.

    from stairloc.inference.stream import localize_stream
    for result in localize_stream(pipeline, frames):   # frames: (rgb, depth, intrinsics[, frame])
        ...

Use onnxruntime sessions with one intra-op thread each (``threads=1``) on a 2-core computer:
the overlap, not the intra-op threads, then keeps both cores busy.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Iterable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any

from stairloc.inference.pipeline import FrameWork, LocalizationResult, Pipeline


def localize_stream(pipeline: Pipeline, frames: Iterable[tuple[Any, ...]],
                    in_flight: int = 3) -> Iterator[LocalizationResult]:
    """Results of ``pipeline.localize(*frame)`` for each frame, in order, stages overlapped.

    Each item of ``frames`` holds the arguments of :meth:`Pipeline.localize` (rgb, depth,
    intrinsics, and optionally the ground frame and an ROI). Every result's ``timings_ms`` has
    the per-stage compute times and ``latency`` (ms from the frame entering to its result).
    An input error in any frame is raised when that frame's turn comes.
    """
    if in_flight < 1:
        raise ValueError(f"in_flight: expected at least 1, got {in_flight}")
    with ThreadPoolExecutor(1, "stairloc-detector") as det_pool, \
            ThreadPoolExecutor(1, "stairloc-lines") as lines_pool:
        pending: deque[tuple[float, Future[FrameWork]]] = deque()

        def lines_after(detected: Future[FrameWork]) -> FrameWork:
            return pipeline.lines_stage(detected.result())

        def finish() -> LocalizationResult:
            t_in, work = pending.popleft()
            result = pipeline.geometry_stage(work.result())
            result.timings_ms["latency"] = (time.perf_counter() - t_in) * 1e3
            return result

        def detect(item: tuple[Any, ...]) -> FrameWork:
            return pipeline.lines_input(pipeline.detect_stage(pipeline.prepare(*item)))

        for item in frames:
            t_in = time.perf_counter()
            detected = det_pool.submit(detect, item)
            pending.append((t_in, lines_pool.submit(lines_after, detected)))
            if len(pending) >= in_flight:
                yield finish()
        while pending:
            yield finish()
