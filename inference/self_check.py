"""The int8 self-check: does this CPU run a bundle's int8 models as the build machine did?

onnxruntime picks its int8 kernels by the CPU's extensions, and without VNNI its u8s8 products
can saturate: an int8 model that matched fp32 where it was exported can lose detections on
another CPU. So a bundle (manifest version 2) carries ``self_check.npz``: a few of its
calibration images, already at each model's input size, with what the fp32 model found on them
(boxes, or line segments, in input pixels). On first use on a machine the int8 models run on
those images, and their output is matched one-to-one against the fp32 reference:

- detector: boxes of the same class at IoU >= 0.5; the fp32 boxes above the confidence
  threshold must be found by int8 boxes above the threshold less a margin, and the other way
  round, so a score that merely crosses the threshold does not count as a miss;
- lines: the share of the fp32 segments' length that lies within 2 px of an int8 segment of
  the same direction (and the other way round), with a margin on the score and the length
  thresholds; end points are not compared, since int8 splits or lengthens a line by a pixel.

Both shares must reach the bundle's ``min_match``. The verdict is cached in the user cache
folder, keyed by the manifest (so by every file's checksum), the CPU's model and extensions and
the onnxruntime version; the bundle itself may be read-only package data.
"""

from __future__ import annotations

import hashlib
import io
import json
import logging
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import cv2
import numpy as np

from stairloc.inference.common.atomic import write_json_atomic
from stairloc.inference.common.cache import cache_dir
from stairloc.inference.common.errors import InputError, ModelFormatError
from stairloc.inference.cpu import cpu_signature
from stairloc.inference.detector import postprocess
from stairloc.inference.lines.mlsd import MLSDDecodeConfig, mlsd_decode, mlsd_preprocess
from stairloc.inference.parity import line_coverage, match_boxes
from stairloc.inference.tensor import nchw_from_uint8

log = logging.getLogger(__name__)

SELF_CHECK_FILE = "self_check.npz"
#: The detector's score margin and the lines' score and length margins (output-map pixels).
BOX_SCORE_MARGIN = 0.1
LINE_SCORE_MARGIN = 0.05
LINE_LENGTH_MARGIN = 2.0
#: Share of the fp32 reference an int8 model must reproduce (and of its own output that must be
#: in the reference), per kind.
MIN_MATCH = {"detector": 0.9, "lines": 0.85}
#: Images per kind carried in the bundle (the ones where fp32 finds the most; a letterboxed
#: detector input is ~60 kB as PNG, an M-LSD one ~250 kB).
IMAGES_PER_KIND = {"detector": 8, "lines": 4}
NMS_IOU = 0.45
#: int8 is a bundle's default precision on a CPU only where it pays: fp32's time per frame
#: (its models' summed) at least this many times int8's. Without VNNI (AVX2 alone) int8 often
#: runs no faster than fp32 and loses a little accuracy.
INT8_MIN_SPEEDUP = 1.1
#: Timed runs of each precision, interleaved, after one warm-up each; a line model with a
#: dynamic input is timed at this side (pixels), about the median region's.
SPEED_ROUNDS = 3
TIMING_LINES_SIDE = 320


@dataclass(frozen=True)
class ModelParity:
    """How one model at one precision reproduces the fp32 reference on the bundle's images."""

    kind: str
    precision: str
    images: int
    reference: int      # fp32 outputs above the threshold (boxes; points along the lines)
    found: int          # this model's outputs above the threshold
    recalled: int       # of the reference, how many this model reproduced
    confirmed: int      # of this model's outputs, how many are in the reference
    min_match: float
    ms: float           # median time of one inference on this machine
    #: Median time of the fp32 twin on the same input, timed in turn with this model (then
    #: ``ms`` is this model's in those same rounds); None where not compared.
    fp32_ms: float | None = None

    @property
    def recall(self) -> float:
        return self.recalled / self.reference if self.reference else 1.0

    @property
    def agreement(self) -> float:
        return self.confirmed / self.found if self.found else 1.0

    @property
    def passed(self) -> bool:
        return min(self.recall, self.agreement) >= self.min_match

    def summary(self) -> str:
        what = "boxes" if self.kind == "detector" else "line length"
        return (f"{self.kind} {self.precision}: {self.recall:.0%} of fp32's {what} reproduced, "
                f"{self.agreement:.0%} of its own confirmed (needs {self.min_match:.0%})")


# -- building the references (at export) ----------------------------------------------------------

def _png(image: np.ndarray) -> np.ndarray:
    ok, buf = cv2.imencode(".png", cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    if not ok:
        raise ValueError("PNG encoding failed")
    return buf.reshape(-1)


def _unpng(buf: np.ndarray) -> np.ndarray:
    img = cv2.imdecode(np.asarray(buf, np.uint8), cv2.IMREAD_COLOR)
    if img is None:
        raise ValueError("not a PNG")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def detector_input(image: np.ndarray) -> np.ndarray:
    """(1, 3, S, S) float32 in [0, 1] of a letterboxed RGB image (S, S, 3) uint8, exactly as
    the detector runtime makes it."""
    return nchw_from_uint8(image, 1.0 / 255.0, 0.0)


def _boxes(raw: np.ndarray, conf: float) -> np.ndarray:
    """(k, 6) x0 y0 x1 y1 conf cls of one YOLOv5 output (1, N, 5 + nc), input pixels."""
    d = postprocess(raw[0], conf, NMS_IOU)
    return np.column_stack([d.xyxy, d.conf, d.cls]).reshape(-1, 6).astype(np.float32)


def _segments(raw: np.ndarray, size: int, cfg: MLSDDecodeConfig) -> np.ndarray:
    """(k, 5) x0 y0 x1 y1 score of one M-LSD output, input pixels."""
    s = mlsd_decode(raw[0], (size, size), cfg)
    return np.column_stack([s.xyxy, s.scores]).reshape(-1, 5).astype(np.float32)


def _lenient(cfg: MLSDDecodeConfig) -> MLSDDecodeConfig:
    return replace(
        cfg, score_threshold=max(cfg.score_threshold - LINE_SCORE_MARGIN, 0.0),
        length_threshold=max(cfg.length_threshold - LINE_LENGTH_MARGIN, 0.0))


def make_detector_references(run, letterboxed: list[np.ndarray], conf: float) -> dict:
    """Arrays for ``self_check.npz`` from the fp32 detector: ``run(x)`` gives its raw output
    for an input :func:`detector_input` makes; ``letterboxed`` are calibration images already
    letterboxed to its input size. Keeps the images where fp32 finds the most boxes."""
    low = max(conf - BOX_SCORE_MARGIN, 0.0)
    found = [_boxes(run(detector_input(im)), low) for im in letterboxed]
    counts = [int((b[:, 4] > conf).sum()) for b in found]
    order = sorted(range(len(found)), key=lambda i: -counts[i])[:IMAGES_PER_KIND["detector"]]
    out: dict[str, np.ndarray] = {"detector_conf": np.float32(conf)}
    for n, i in enumerate(sorted(order)):
        out[f"detector_image_{n}"] = _png(letterboxed[i])
        out[f"detector_boxes_{n}"] = found[i]
    return out


def make_lines_references(run, images: list[np.ndarray], size: int,
                          cfg: MLSDDecodeConfig = MLSDDecodeConfig()) -> dict:
    """Arrays for ``self_check.npz`` from the fp32 M-LSD: ``run(x)`` gives its raw output for
    :func:`~stairloc.inference.lines.mlsd.mlsd_preprocess`'s input; ``images`` are RGB
    calibration images (resized here to ``size``)."""
    resized = [cv2.resize(im, (size, size), interpolation=cv2.INTER_AREA) for im in images]
    found = [_segments(run(mlsd_preprocess(im, size)), size, _lenient(cfg)) for im in resized]
    counts = [int((s[:, 4] > cfg.score_threshold).sum()) for s in found]
    order = sorted(range(len(found)), key=lambda i: -counts[i])[:IMAGES_PER_KIND["lines"]]
    out: dict[str, np.ndarray] = {
        "lines_size": np.int32(size),
        "lines_thresholds": np.float32([cfg.score_threshold, cfg.length_threshold, cfg.top_k])}
    for n, i in enumerate(sorted(order)):
        out[f"lines_image_{n}"] = _png(resized[i])
        out[f"lines_segments_{n}"] = found[i]
    return out


def references_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    """The content of ``self_check.npz`` for reference arrays."""
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return buf.getvalue()


def read_references(path: Path) -> dict[str, np.ndarray]:
    """The arrays of a ``self_check.npz`` (never pickles); ModelFormatError naming the file."""
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError) as exc:
        raise ModelFormatError(f"{path}: not a self-check file ({exc})") from None


def kinds_in(arrays: dict[str, np.ndarray]) -> list[str]:
    return [k for k in ("detector", "lines") if f"{k}_image_0" in arrays]


def _series(arrays: dict[str, np.ndarray], prefix: str) -> list[np.ndarray]:
    out, n = [], 0
    while f"{prefix}_{n}" in arrays:
        out.append(arrays[f"{prefix}_{n}"])
        n += 1
    return out


# -- checking (on the machine that runs the bundle) -----------------------------------------------

def _timed(run, x: np.ndarray, times: list[float]) -> np.ndarray:
    t = time.perf_counter()
    raw = run(x)
    times.append((time.perf_counter() - t) * 1e3)
    return raw


def check_detector(run, arrays: dict[str, np.ndarray], precision: str, repeat: int = 1
                   ) -> ModelParity:
    """Match a detector's output (``run`` as in :func:`make_detector_references`) against the
    references; ``repeat`` > 1 times each image that many times more."""
    conf = float(arrays["detector_conf"])
    low = max(conf - BOX_SCORE_MARGIN, 0.0)
    images = [_unpng(b) for b in _series(arrays, "detector_image")]
    refs = _series(arrays, "detector_boxes")
    times: list[float] = []
    reference = found = recalled = confirmed = 0
    for im, ref in zip(images, refs, strict=True):
        x = detector_input(im)
        got = _boxes(_timed(run, x, times), low)
        for _ in range(repeat - 1):
            _timed(run, x, times)
        r_hi, g_hi = ref[ref[:, 4] > conf], got[got[:, 4] > conf]
        reference, found = reference + len(r_hi), found + len(g_hi)
        recalled += match_boxes(r_hi[:, :4], r_hi[:, 5], got[:, :4], got[:, 5], 0.5)
        confirmed += match_boxes(g_hi[:, :4], g_hi[:, 5], ref[:, :4], ref[:, 5], 0.5)
    return ModelParity("detector", precision, len(images), reference, found, recalled,
                       confirmed, MIN_MATCH["detector"], float(np.median(times)))


def check_lines(run, arrays: dict[str, np.ndarray], precision: str, repeat: int = 1
                ) -> ModelParity:
    """Match an M-LSD's segments (``run`` as in :func:`make_lines_references`) against the
    references."""
    size = int(arrays["lines_size"])
    score, length, top_k = (float(v) for v in arrays["lines_thresholds"])
    cfg = MLSDDecodeConfig(score, length, int(top_k))
    images = [_unpng(b) for b in _series(arrays, "lines_image")]
    refs = _series(arrays, "lines_segments")
    times: list[float] = []
    reference = found = recalled = confirmed = 0
    for im, ref in zip(images, refs, strict=True):
        x = mlsd_preprocess(im, size)
        got = _segments(_timed(run, x, times), size, _lenient(cfg))
        for _ in range(repeat - 1):
            _timed(run, x, times)
        r_hi = ref[(ref[:, 4] > score) & _longer(ref, length, size)]
        g_hi = got[(got[:, 4] > score) & _longer(got, length, size)]
        n, k = line_coverage(r_hi[:, :4], got[:, :4])
        reference, recalled = reference + n, recalled + k
        n, k = line_coverage(g_hi[:, :4], ref[:, :4])
        found, confirmed = found + n, confirmed + k
    return ModelParity("lines", precision, len(images), reference, found, recalled, confirmed,
                       MIN_MATCH["lines"], float(np.median(times)))


def _longer(seg: np.ndarray, length_map_px: float, size: int) -> np.ndarray:
    """Segments (input pixels of an S x S input) longer than the decoder's threshold, which is
    in output-map pixels at a 512 input (the map is half the input; see ``mlsd_decode``)."""
    return (np.hypot(seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1])
            > 2.0 * length_map_px * size / 512.0)


def _runner(path: Path, what: str, threads: int | None):
    """``run(x)``: the model's first output for input x; ``run.dynamic``: whether its input
    size is free."""
    from stairloc.inference.onnx_session import open_session, static_dim

    session = open_session(path, what, threads)
    name = session.get_inputs()[0].name

    def run(x: np.ndarray) -> np.ndarray:
        return session.run(None, {name: x})[0]

    run.dynamic = static_dim(session.get_inputs()[0].shape[-1]) is None
    return run


def time_in_turn(run, twin, x: np.ndarray, rounds: int = SPEED_ROUNDS) -> tuple[float, float]:
    """Median ms of ``run(x)`` and of ``twin(x)``, run in turn ``rounds`` times after one
    warm-up each, so that both see the same state of the machine."""
    times: tuple[list[float], list[float]] = ([], [])
    run(x)
    twin(x)
    for _ in range(rounds):
        for f, t in zip((run, twin), times, strict=True):
            _timed(f, x, t)
    return float(np.median(times[0])), float(np.median(times[1]))


def _timing_input(kind: str, arrays: dict[str, np.ndarray], dynamic: bool) -> np.ndarray:
    """The first reference image as the model's input; a dynamic line model's at
    :data:`TIMING_LINES_SIDE`, the size it mostly runs at on regions."""
    image = _unpng(arrays[f"{kind}_image_0"])
    if kind == "detector":
        return detector_input(image)
    side = TIMING_LINES_SIDE if dynamic else int(arrays["lines_size"])
    if side != image.shape[0]:
        image = cv2.resize(image, (side, side), interpolation=cv2.INTER_AREA)
    return mlsd_preprocess(image, side)


def check_models(root: Path, models: dict[str, Path], precision: str, repeat: int = 1,
                 threads: int | None = None, fp32_twins: dict[str, Path] | None = None,
                 timing_threads: int = 1) -> list[ModelParity]:
    """Run ``models`` (kind -> ONNX file) of a bundle on its self-check images with ``threads``
    intra-op threads (None: onnxruntime's default); each one with an fp32 twin in
    ``fp32_twins`` is also timed in turn with it (:func:`time_in_turn`), both in sessions of
    their own with ``timing_threads``: the idle pool of one session spinning beside the other's
    run would skew the comparison, and one thread is how a stream runs them on a small CPU,
    while the parity pass, most of a first load's time, is as fast as the CPU allows."""
    arrays = read_references(root / SELF_CHECK_FILE)
    out = []
    for kind in kinds_in(arrays):
        if kind not in models:
            continue
        what = f"the bundle's {precision} {kind}"
        run = _runner(models[kind], what, threads)
        check = check_detector if kind == "detector" else check_lines
        parity = check(run, arrays, precision, repeat)
        if fp32_twins and kind in fp32_twins:
            if threads != timing_threads:
                run = _runner(models[kind], what, timing_threads)
            twin = _runner(fp32_twins[kind], f"the bundle's fp32 {kind}", timing_threads)
            ms, fp32_ms = time_in_turn(run, twin, _timing_input(kind, arrays, run.dynamic))
            parity = replace(parity, ms=ms, fp32_ms=fp32_ms)
        out.append(parity)
    return out


def int8_pays(parity: list[ModelParity]) -> bool | None:
    """Whether int8 runs a frame (one inference of each model) at least
    :data:`INT8_MIN_SPEEDUP` times faster than fp32 on this machine; None where its models were
    not timed against their fp32 twins."""
    if not parity or any(p.fp32_ms is None for p in parity):
        return None
    return sum(p.fp32_ms for p in parity) >= INT8_MIN_SPEEDUP * sum(p.ms for p in parity)


def speed_summary(parity: list[ModelParity]) -> str:
    """'int8 x ms, fp32 y ms a frame' of a timed verdict."""
    return (f"int8 {sum(p.ms for p in parity):.1f} ms, fp32 "
            f"{sum(p.fp32_ms or 0.0 for p in parity):.1f} ms a frame")


def verdict_path(manifest_bytes: bytes) -> Path:
    """The cache file of this bundle's verdict on this CPU and onnxruntime."""
    import onnxruntime

    key = hashlib.sha256(manifest_bytes + b"\0" + cpu_signature().encode() + b"\0"
                         + onnxruntime.__version__.encode()).hexdigest()[:32]
    return cache_dir() / "self_check" / f"{key}.json"


def cached_verdict(root: Path, manifest_bytes: bytes, models: dict[str, Path],
                   fp32_twins: dict[str, Path] | None = None) -> list[ModelParity]:
    """The int8 models' parity on this machine (and, with ``fp32_twins``, their speed against
    fp32): from the cache, else measured and cached."""
    path = verdict_path(manifest_bytes)
    try:
        record = json.loads(path.read_text())
        cached = [ModelParity(**m) for m in record["models"]]
        if not fp32_twins or all(m.fp32_ms is not None for m in cached):
            return cached
    except (OSError, ValueError, KeyError, TypeError):
        pass
    t = time.perf_counter()
    result = check_models(root, models, "int8", fp32_twins=fp32_twins)
    log.info("int8 self-check of %s on this CPU: %s%s (%.2f s)", root,
             "; ".join(r.summary() for r in result),
             f"; {speed_summary(result)}" if int8_pays(result) is not None else "",
             time.perf_counter() - t)
    cache_verdict(manifest_bytes, root, result)
    return result


def cache_verdict(manifest_bytes: bytes, root: Path, result: list[ModelParity]) -> None:
    """Store a verdict; a cache folder that cannot be written is skipped with a debug line."""
    try:
        write_json_atomic(verdict_path(manifest_bytes),
                          {"bundle": str(root), "cpu": cpu_signature(),
                           "models": [asdict(r) for r in result]})
    except (OSError, InputError) as exc:
        log.debug("int8 self-check verdict not cached (%s)", exc)
