"""``stairloc bench localization``: the paper's Table I on synthetic frames with exact truth.

Configurations ``1m-front 3m-front 3m-left 3m-right 5m-front 5m-left 5m-right`` ("dist" = the
first nosing's distance along the level camera's z; "left" = the camera 1 m to the left of the
staircase, which then stands at camera x = +1 m), each for the indoor and the outdoor scene
configs, upstairs and downstairs, with a level camera and with the camera pitched down 15 deg
(the true gravity is given to the pipeline, and the camera height unless
``--no-camera-height``); plus scenes without stairs. Each frame is a fresh
seed. Errors are estimate - truth in the camera frame; yaw errors wrapped to (-90, 90].
Statistics are over frames where a staircase was reported with its first step within 0.5 m of
the truth; the others are misses. Truth comes from the scene model (data/synth/truth.py).
"""

from __future__ import annotations

import itertools
import logging
import math
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from tqdm import tqdm

from stairloc import __version__
from stairloc.benchmarks.machine import machine_record
from stairloc.data.synth.lookalikes import LOOKALIKE_KINDS
from stairloc.data.synth.render import Frame, render_scene
from stairloc.data.synth.scene import SynthConfig, load_synth_config, sample_scene
from stairloc.inference.common.atomic import write_bytes_atomic, write_json_atomic
from stairloc.inference.common.errors import InputError
from stairloc.inference.geometry.fitting import wrap_axial_deg
from stairloc.inference.geometry.gravity import ground_frame_from_gravity
from stairloc.inference.pipeline import Pipeline, box_to_roi
from stairloc.inference.visualize import encode_png

log = logging.getLogger(__name__)

#: (name, distance along camera z in metres, staircase x in the camera frame in metres).
PLACEMENTS = {
    "1m-front": (1.0, 0.0), "3m-front": (3.0, 0.0), "3m-left": (3.0, 1.0),
    "3m-right": (3.0, -1.0), "5m-front": (5.0, 0.0), "5m-left": (5.0, 1.0),
    "5m-right": (5.0, -1.0),
}
QUICK = ("3m-front", "5m-left")
MATCH_RADIUS_M = 0.5
PITCHED_DEG = 15.0


@dataclass
class FrameScore:
    detected: bool                 # reported, first step within MATCH_RADIUS_M of the truth
    reported: bool
    direction_ok: bool | None
    mean_err: np.ndarray | None
    first_err: np.ndarray | None
    yaw_err: float | None
    rise_err: float | None
    run_err: float | None
    width_err: float | None
    ms: float
    miss: str | None = None        # why a frame with a staircase was not detected (a stage)
    #: False where the frame's staircase lies wholly out of view (no nosing in the image): it
    #: counts neither as found nor as missed (a report there is tallied on its own).
    in_view: bool = True
    #: The first step's error along the true first nosing (metres, signed): where on the
    #: step edge, which a frame that sees part of the nosing cannot know; the rest of
    #: ``first_err`` is the distance from that edge.
    first_along: float | None = None


#: A pipeline reason's start -> the stage it names, for the tally of misses.
MISS_STAGES = (
    ("the detector found no staircase, and the floor edge", "brink proposal not confirmed"),
    ("the detector found no staircase, and the steps that depth shows",
     "rise proposal not confirmed"),
    ("the detector found no staircase", "detector: no box"),
    ("no line segments", "lines: none found"),
    ("no parallel segments", "lines: no parallel set"),
    ("no segment gave a horizontal 3D line", "depth: no horizontal 3D line"),
    ("only a brink, and its yaw is uncertain", "brink: yaw uncertain"),
    ("only a brink in the image lines, and depth shows no", "brink: no edge in depth"),
    ("the floor edge in depth has too small a drop", "brink: drop too small"),
    ("nosings spaced like steps that do not overlap", "step model: nosings not side by side"),
    ("only ", "step model: too few nosings"),
)
#: A phrase anywhere in a reason that starts with a number -> its stage.
MISS_PHRASES = (
    ("of the depth between the nosings lies beyond them", "see-through: depth beyond nosings"),
)
OFF_TARGET = f"estimate off target (> {MATCH_RADIUS_M} m)"


def miss_stage(reason: str | None) -> str:
    """The stage a pipeline's no-stair reason names (the reason itself when none matches)."""
    text = reason or ""
    for start, stage in MISS_STAGES:
        if text.startswith(start):
            return stage
    for phrase, stage in MISS_PHRASES:
        if phrase in text:
            return stage
    return reason or "unknown"


def _roi_from_truth(frame: Frame, margin: float = 0.05) -> tuple[int, int, int, int] | None:
    s = frame.truth["stair"]
    if not s or not s["bbox_xyxy"]:
        return None
    return box_to_roi(s["bbox_xyxy"], margin, frame.intrinsics.width, frame.intrinsics.height)


def score_frame(pipeline: Pipeline, frame: Frame, gt_roi: bool,
                camera_height: bool = True) -> FrameScore:
    """Run the pipeline on one frame (the true gravity given, and the camera height unless
    ``camera_height`` is False) and score it."""
    cam = frame.camera
    gframe = ground_frame_from_gravity(frame.gravity_camera,
                                       cam.height_m if camera_height else None)
    roi = _roi_from_truth(frame) if gt_roi else None
    res = pipeline.localize(frame.rgb, frame.depth, frame.intrinsics, frame=gframe, roi=roi)
    ms = res.timings_ms["total"]
    truth = frame.truth["stair"]
    e = res.estimate
    if truth is not None and not truth["n_visible_nosings"]:
        return FrameScore(False, e is not None, None, None, None, None, None, None, None, ms,
                          None, in_view=False)
    if truth is None or e is None:
        return FrameScore(False, e is not None, None, None, None, None, None, None, None, ms,
                          miss_stage(res.reason) if truth is not None else None)
    first_err = np.asarray(e.first_step_m) - np.asarray(truth["first_step_m"])
    if np.linalg.norm(first_err) > MATCH_RADIUS_M:
        return FrameScore(False, True, None, None, None, None, None, None, None, ms, OFF_TARGET)
    mean_err = (np.asarray(e.position_m) - np.asarray(truth["position_m"])
                if truth["position_m"] is not None else None)
    two = truth["n_visible_nosings"] >= 2
    nosing = np.subtract(truth["nosings"][0]["p1_m"], truth["nosings"][0]["p0_m"])
    along = float(first_err @ nosing / max(float(np.linalg.norm(nosing)), 1e-9))
    return FrameScore(
        True, True, e.direction == truth["direction"], mean_err, first_err,
        wrap_axial_deg(e.yaw_deg - truth["yaw_deg"]),
        (e.rise_m - truth["rise_m"]) if two and e.rise_m is not None else None,
        (e.run_m - truth["run_m"]) if two and e.run_m is not None else None,
        (e.width_m - truth["width_m"]) if e.width_m is not None else None, ms,
        first_along=along)


def _stats(values: list[np.ndarray]) -> dict[str, list[float] | None]:
    if not values:
        return {"err_mean_m": None, "err_std_m": None}
    a = np.stack(values)
    return {"err_mean_m": a.mean(axis=0).tolist(), "err_std_m": a.std(axis=0).tolist()}


def _mean(values: list[float | None]) -> float | None:
    v = [x for x in values if x is not None]
    return float(np.mean(v)) if v else None


def _std(values: list[float | None]) -> float | None:
    v = [x for x in values if x is not None]
    return float(np.std(v)) if v else None


def _in_view(scores: list[FrameScore]) -> tuple[list[FrameScore], dict[str, int]]:
    """The frames whose staircase shows in the image, and a tally of the others (how many, and
    in how many of them something was reported anyway)."""
    out = [s for s in scores if not s.in_view]
    return ([s for s in scores if s.in_view],
            {"out_of_view": len(out), "reported_out_of_view": sum(s.reported for s in out)})


def summarize(name: str, scene: str, direction: str, camera: str,
              scores: list[FrameScore]) -> dict[str, Any]:
    timed = scores
    scores, hidden = _in_view(scores)
    det = [s for s in scores if s.detected]
    return {
        "name": name, "scene": scene, "direction": direction, "camera": camera,
        "frames": len(scores), **hidden, "detected": len(det),
        "detection_rate": len(det) / len(scores) if scores else 0.0,
        "direction_accuracy": (sum(bool(s.direction_ok) for s in det) / len(det)
                               if det else None),
        "mean_point": _stats([s.mean_err for s in det if s.mean_err is not None]),
        "first_step": _stats([s.first_err for s in det]),
        "yaw_err_mean_deg": _mean([s.yaw_err for s in det]),
        "yaw_err_std_deg": _std([s.yaw_err for s in det]),
        "rise_err_mean_m": _mean([s.rise_err for s in det]),
        "run_err_mean_m": _mean([s.run_err for s in det]),
        "width_err_mean_m": _mean([s.width_err for s in det]),
        "n_rise_run": sum(s.rise_err is not None for s in det),
        "ms_per_frame": float(np.mean([s.ms for s in timed])) if timed else None,
        "misses": misses(scores),
        # Every frame in render order, so that two records of the same seed can be compared
        # frame by frame (on the frames both found, say).
        "per_frame": [_frame_record(s) for s in timed],
    }


def _frame_record(s: FrameScore) -> dict[str, Any]:
    """One frame's outcome for the record: errors in metres (camera frame) and degrees."""
    def rounded(v: np.ndarray | None) -> list[float] | None:
        return None if v is None else [round(float(x), 4) for x in v]

    return {"in_view": s.in_view, "reported": s.reported, "detected": s.detected,
            "miss": s.miss, "first_step_err_m": rounded(s.first_err),
            "first_step_along_m": None if s.first_along is None else round(s.first_along, 4),
            "mean_point_err_m": rounded(s.mean_err),
            "yaw_err_deg": None if s.yaw_err is None else round(float(s.yaw_err), 3)}


def misses(scores: list[FrameScore]) -> dict[str, int]:
    """Frames with a staircase that were not detected, by the stage that lost them."""
    out: dict[str, int] = {}
    for sc in scores:
        if not sc.detected and sc.miss:
            out[sc.miss] = out.get(sc.miss, 0) + 1
    return dict(sorted(out.items(), key=lambda kv: -kv[1]))


@dataclass(frozen=True)
class BenchSpec:
    frames: int = 10
    quick: bool = False
    gt_roi: bool = False
    no_stair_frames: int | None = None
    #: Stair-free frames per look-alike kind (None: 3 per scene kind, 1 with ``quick``).
    lookalike_frames: int | None = None
    seed: int = 1000
    placements: tuple[str, ...] | None = None
    sensor: str | None = None            # the renderer's depth sensor model (None: configs')
    open_risers: bool = False            # every flight with open risers
    #: False: the pipeline is given gravity but not the camera height (as a user who passes
    #: no --camera-height).
    camera_height: bool = True


@dataclass
class Variant:
    """One pipeline to score: a label for the tables and the models it ran."""

    label: str
    pipeline: Pipeline
    models: dict[str, Any]


def check_placements(names: tuple[str, ...]) -> tuple[str, ...]:
    """``names`` if each is a placement of :data:`PLACEMENTS`, else an InputError naming the
    unknown ones."""
    unknown = [p for p in names if p not in PLACEMENTS]
    if unknown:
        raise InputError(f"--configs: unknown {', '.join(unknown)} (expected some of "
                         f"{', '.join(PLACEMENTS)})")
    return names


def build_variants(lines: list[str | None], precisions: list[str | None], *,
                   bundle: str | Path | None = None, detector: str | Path | None = None,
                   config: str | Path | None = None, threads: int | None = None,
                   gt_roi: bool = False) -> list[Variant]:
    """One variant per line backend x precision, as :meth:`Pipeline.open` builds them (so the
    default bundle runs where no model is named). A line backend ``"bundle"`` is the bundle's
    own. Variants that would run the same (e.g. LSD at two detector precisions with the true
    box) are kept once."""
    variants: list[Variant] = []
    for line, precision in itertools.product(lines, precisions):
        if line == "bundle":
            if not bundle:
                raise InputError("--lines bundle: names the line model of --bundle; give one")
            line = None
        pipeline = Pipeline.open(bundle=bundle, detector=detector, lines=line, config=config,
                                 precision=precision, threads=threads)
        models = {**pipeline.models_record(),
                  "lines_file": line if line and line != "lsd" else None}
        label = pipeline.lines.name
        if line and line != "lsd":
            label += f" ({Path(line).name})"
        if pipeline.detector is not None and not gt_roi:
            label += f", detector {pipeline.bundle.precision if pipeline.bundle else 'fp32'}"
        if label not in {v.label for v in variants}:
            variants.append(Variant(label, pipeline, models))
    return variants


def overall(scores: list[FrameScore]) -> dict[str, Any]:
    """One line for all frames with a staircase: rates, and median / 90th-percentile errors
    (first step: Euclidean, cm, and split into along the true first nosing and off it; yaw:
    absolute, degrees) over the detected ones. Frames whose staircase is wholly out of view
    are counted apart (``out_of_view``)."""
    timed = scores
    scores, hidden = _in_view(scores)
    det = [s for s in scores if s.detected]
    first = [float(np.linalg.norm(s.first_err)) * 100 for s in det]
    split = [(abs(s.first_along) * 100,
              math.sqrt(max(float(s.first_err @ s.first_err) - s.first_along**2, 0.0)) * 100)
             for s in det if s.first_along is not None]
    along, off = [a for a, _ in split], [o for _, o in split]
    yaw = [abs(s.yaw_err) for s in det if s.yaw_err is not None]

    def pct(v: list[float], q: float) -> float | None:
        return float(np.percentile(v, q)) if v else None

    return {"frames": len(scores), **hidden, "detected": len(det),
            "detection_rate": len(det) / len(scores) if scores else 0.0,
            "direction_accuracy": (sum(bool(s.direction_ok) for s in det) / len(det)
                                   if det else None),
            "first_step_err_median_cm": pct(first, 50), "first_step_err_p90_cm": pct(first, 90),
            "first_step_along_median_cm": pct(along, 50),
            "first_step_along_p90_cm": pct(along, 90),
            "first_step_off_nosing_median_cm": pct(off, 50),
            "first_step_off_nosing_p90_cm": pct(off, 90),
            "yaw_abs_err_median_deg": pct(yaw, 50), "yaw_abs_err_p90_deg": pct(yaw, 90),
            "ms_per_frame": float(np.mean([s.ms for s in timed])) if timed else None,
            "misses": misses(scores)}


def run_benchmark(variants: list[Variant], spec: BenchSpec,
                  scene_configs: dict[str, SynthConfig]) -> list[dict[str, Any]]:
    """Render every configuration's frames once and score each variant on the same frames;
    one JSON record per variant."""
    names = spec.placements or (QUICK if spec.quick else tuple(PLACEMENTS))
    scenes = ("indoor",) if spec.quick else tuple(scene_configs)
    cameras = (("level", 0.0),) if spec.quick else (("level", 0.0), ("pitched", PITCHED_DEG))
    jobs = [(n, sc, d, c) for n in names for sc in scenes for d in ("up", "down")
            for c in cameras]
    configs: list[list[dict[str, Any]]] = [[] for _ in variants]
    every: list[list[FrameScore]] = [[] for _ in variants]
    seed = spec.seed
    t0 = time.perf_counter()
    bar = tqdm(total=len(jobs) * spec.frames, desc="bench", unit="frame", disable=None)
    for name, scene_name, direction, (cam_name, pitch) in jobs:
        dist, lateral = PLACEMENTS[name]
        cfg = replace(scene_configs[scene_name], yaw_deg=(-10.0, 10.0), pitch_deg=(pitch, pitch))
        if spec.open_risers:
            cfg = replace(cfg, open_risers_probability=1.0)
        scores: list[list[FrameScore]] = [[] for _ in variants]
        for _ in range(spec.frames):
            scene = sample_scene(cfg, seed, direction=direction, distance_m=dist,
                                 lateral_m=lateral, pitch_deg=pitch, with_stairs=True)
            frame = render_scene(scene)
            for k, v in enumerate(variants):
                scores[k].append(score_frame(v.pipeline, frame, spec.gt_roi,
                                             spec.camera_height))
            seed += 1
            bar.update(1)
        for k in range(len(variants)):
            configs[k].append(summarize(name, scene_name, direction, cam_name, scores[k]))
            every[k].extend(scores[k])
    bar.close()
    fp, n_free = _false_positives(variants, spec, scene_configs, scenes, cameras, seed)
    wall = time.perf_counter() - t0
    machine = machine_record()
    return [{"label": v.label, "configs": configs[k], "overall": overall(every[k]),
             "no_stair_frames": n_free,
             "false_positive_rate": (sum(t[0] for t in fp[k].values()) / n_free
                                     if n_free else None),
             "false_positives": {kind: {"reported": t[0], "frames": t[1]}
                                 for kind, t in fp[k].items()},
             "gt_roi": spec.gt_roi, "sensor": spec.sensor or "analytic",
             "open_risers": spec.open_risers, "camera_height_given": spec.camera_height,
             "models": v.models,
             "wall_s": wall, "machine": machine,
             "version": __version__} for k, v in enumerate(variants)]


def _false_positives(variants: list[Variant], spec: BenchSpec,
                     scene_configs: dict[str, SynthConfig], scenes: tuple[str, ...],
                     cameras: tuple, seed: int) -> tuple[list[dict[str, list[int]]], int]:
    """Per variant, per kind of stair-free frame ("plain" or a look-alike), [reported,
    frames]; and how many stair-free frames there were. Seeds go on from ``seed``."""
    n_plain = spec.no_stair_frames if spec.no_stair_frames is not None else (
        2 if spec.quick else 2 * spec.frames * len(scenes))
    n_each = spec.lookalike_frames if spec.lookalike_frames is not None else (
        1 if spec.quick else 3 * len(scenes))
    free = ([(None, i) for i in range(n_plain)]
            + [(kind, i) for kind in LOOKALIKE_KINDS for i in range(n_each)])
    fp: list[dict[str, list[int]]] = [{} for _ in variants]
    for kind, i in tqdm(free, desc="stair-free", unit="frame", disable=None):
        scene_name = scenes[i % len(scenes)]
        cfg = scene_configs[scene_name]
        if kind is not None:      # level and pitched cameras in turn, as the staircases
            pitch = cameras[(i // len(scenes)) % len(cameras)][1]
            cfg = replace(cfg, pitch_deg=(pitch, pitch))
        frame = render_scene(sample_scene(cfg, seed, with_stairs=False, lookalike=kind))
        seed += 1
        for k, v in enumerate(variants):
            tally = fp[k].setdefault(kind or "plain", [0, 0])
            tally[0] += score_frame(v.pipeline, frame, False, spec.camera_height).reported
            tally[1] += 1
    return fp, len(free)


def _fmt(v: float | None, scale: float = 1.0, digits: int = 1) -> str:
    return "-" if v is None else f"{v * scale:+.{digits}f}"


def _pm(stats: dict[str, Any], scale: float = 100.0) -> str:
    if stats["err_mean_m"] is None:
        return "-"
    return " ".join(f"{m * scale:+.1f}±{s * scale:.1f}"
                    for m, s in zip(stats["err_mean_m"], stats["err_std_m"], strict=True))


def markdown_table(record: dict[str, Any]) -> str:
    """The paper's form: mean ± std of the X, Y, Z (cm) and yaw (deg) errors per configuration."""
    head = ("| config | scene | dir | camera | det | dir ok | first step X Y Z (cm) | "
            "mean point X Y Z (cm) | yaw (deg) | rise / run / width (cm) | ms |")
    lines = [head, "|" + "---|" * 11]
    for c in record["configs"]:
        yaw = ("-" if c["yaw_err_mean_deg"] is None else
               f"{c['yaw_err_mean_deg']:+.2f}±{c['yaw_err_std_deg']:.2f}")
        acc = "-" if c["direction_accuracy"] is None else f"{100 * c['direction_accuracy']:.0f}%"
        lines.append(
            f"| {c['name']} | {c['scene']} | {c['direction']} | {c['camera']} | "
            f"{c['detected']}/{c['frames']} | {acc} | {_pm(c['first_step'])} | "
            f"{_pm(c['mean_point'])} | {yaw} | {_fmt(c['rise_err_mean_m'], 100)} / "
            f"{_fmt(c['run_err_mean_m'], 100)} / {_fmt(c['width_err_mean_m'], 100)} | "
            f"{c['ms_per_frame']:.0f} |")
    fpr = record["false_positive_rate"]
    lines.append("")
    lines.append("Overall: " + _overall_text(record["overall"]) + ".")
    hidden = record["overall"].get("out_of_view")
    if hidden:
        lines.append(f"Left out: {hidden} frame(s) whose staircase lies wholly out of view (no "
                     f"nosing in the image); something was reported in "
                     f"{record['overall']['reported_out_of_view']} of them.")
    lost = record["overall"].get("misses") or {}
    if lost:
        lines.append("Misses by the stage that lost them: "
                     + "; ".join(f"{k} {v}" for k, v in lost.items()) + ".")
    kinds = record.get("false_positives") or {}
    per_kind = (" (" + ", ".join(f"{k} {t['reported']}/{t['frames']}" for k, t in kinds.items())
                + ")") if kinds else ""
    lines.append(f"False positives on {record['no_stair_frames']} stair-free frames: "
                 f"{'-' if fpr is None else f'{100 * fpr:.0f}%'}{per_kind}; line backend "
                 f"{record['models'].get('lines')}; gt-roi {record['gt_roi']}; depth sensor "
                 f"{record.get('sensor', 'analytic')}"
                 + ("; no camera height given" if record.get("camera_height_given") is False
                    else "") + ".")
    return "\n".join(lines)


def _overall_text(o: dict[str, Any]) -> str:
    def f(v: float | None, unit: str) -> str:
        return "-" if v is None else f"{v:.1f}{unit}"

    acc = "-" if o["direction_accuracy"] is None else f"{100 * o['direction_accuracy']:.0f}%"
    return (f"detected {o['detected']}/{o['frames']} ({100 * o['detection_rate']:.0f}%), "
            f"direction right {acc}, first-step error median "
            f"{f(o['first_step_err_median_cm'], ' cm')} "
            f"(p90 {f(o['first_step_err_p90_cm'], ' cm')}; along the nosing "
            f"{f(o['first_step_along_median_cm'], '')} / "
            f"{f(o['first_step_along_p90_cm'], ' cm')}, off it "
            f"{f(o['first_step_off_nosing_median_cm'], '')} / "
            f"{f(o['first_step_off_nosing_p90_cm'], ' cm')}),"
            f" |yaw error| median {f(o['yaw_abs_err_median_deg'], ' deg')} "
            f"(p90 {f(o['yaw_abs_err_p90_deg'], ' deg')})")


def comparison_table(records: list[dict[str, Any]]) -> str:
    """One row per variant, all scored on the same frames."""
    lines = ["| variant | lines | detector | detected | direction ok | first step median / p90 "
             "(cm) | abs yaw median / p90 (deg) | false positives | ms/frame |",
             "|" + "---|" * 9]
    for r in records:
        o = r["overall"]

        def f(v: float | None) -> str:
            return "-" if v is None else f"{v:.1f}"

        acc = "-" if o["direction_accuracy"] is None else f"{100 * o['direction_accuracy']:.0f}%"
        fpr = r["false_positive_rate"]
        det = "true box" if r["gt_roi"] else (Path(r["models"]["detector"]).name
                                               if r["models"].get("detector") else "none")
        lines.append(f"| {r['label']} | {r['models'].get('lines')} | {det} | "
                     f"{100 * o['detection_rate']:.0f}% | {acc} | "
                     f"{f(o['first_step_err_median_cm'])} / {f(o['first_step_err_p90_cm'])} | "
                     f"{f(o['yaw_abs_err_median_deg'])} / {f(o['yaw_abs_err_p90_deg'])} | "
                     f"{'-' if fpr is None else f'{100 * fpr:.0f}%'} | {f(o['ms_per_frame'])} |")
    return "\n".join(lines)


def plot_error_vs_distance(record: dict[str, Any], path: str | Path) -> Path:
    """PNG (OpenCV drawing): |mean first-step error| (cm) against distance, one line per
    scene / direction / camera, front configurations."""
    w, h, m = 720, 420, 60
    img = np.full((h, w, 3), 255, np.uint8)
    rows = [c for c in record["configs"] if c["name"].endswith("front")
            and c["first_step"]["err_mean_m"] is not None]
    series: dict[str, list[tuple[float, float]]] = {}
    for c in rows:
        d = PLACEMENTS[c["name"]][0]
        err = float(np.linalg.norm(c["first_step"]["err_mean_m"])) * 100
        series.setdefault(f"{c['scene']} {c['direction']} {c['camera']}", []).append((d, err))
    ymax = max([e for s in series.values() for _, e in s] + [10.0]) * 1.1
    def to_px(d: float, e: float) -> tuple[int, int]:
        return int(m + (d - 0.5) / 5.0 * (w - 2 * m)), int(h - m - e / ymax * (h - 2 * m))
    cv2.line(img, (m, h - m), (w - m, h - m), (0, 0, 0), 1)
    cv2.line(img, (m, h - m), (m, m), (0, 0, 0), 1)
    for d in (1, 3, 5):
        x, _ = to_px(d, 0)
        cv2.putText(img, f"{d} m", (x - 12, h - m + 20), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
                    (0, 0, 0), 1, cv2.LINE_AA)
    for k in range(5):
        e = ymax * k / 4
        _, y = to_px(0.5, e)
        cv2.putText(img, f"{e:.0f}", (m - 35, y + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0),
                    1, cv2.LINE_AA)
    cv2.putText(img, "|mean first-step error| (cm) vs distance", (m, m - 25),
                cv2.FONT_HERSHEY_SIMPLEX, 0.55, (0, 0, 0), 1, cv2.LINE_AA)
    palette = [(200, 60, 60), (60, 160, 60), (60, 60, 200), (0, 150, 200), (160, 60, 160),
               (100, 100, 100), (0, 200, 120), (200, 140, 0)]
    for k, (label, pts) in enumerate(sorted(series.items())):
        col = palette[k % len(palette)]
        pts = sorted(pts)
        for a, b in itertools.pairwise(pts):
            cv2.line(img, to_px(*a), to_px(*b), col, 2, cv2.LINE_AA)
        for p in pts:
            cv2.circle(img, to_px(*p), 4, col, -1, cv2.LINE_AA)
        cv2.putText(img, label, (w - m - 170, m + 16 * k), cv2.FONT_HERSHEY_SIMPLEX, 0.4, col, 1,
                    cv2.LINE_AA)
    return write_bytes_atomic(path, encode_png(img))


def bench_localization(variants: list[Variant], spec: BenchSpec,
                       json_out: str | Path | None) -> tuple[dict[str, Any], str]:
    """Run, write the JSON (and the markdown and plot beside it), return (record, markdown).

    One variant: the record is that variant's. Several: ``{"variants": [record, ...]}`` and
    the markdown starts with a comparison table (same frames for all)."""
    scene_configs = {name: load_synth_config(name, spec.sensor) for name in ("indoor", "outdoor")}
    records = run_benchmark(variants, spec, scene_configs)
    tables = [markdown_table(r) for r in records]
    if len(records) == 1:
        record, text = records[0], tables[0]
    else:
        record = {"variants": records}
        text = "\n\n".join([comparison_table(records)]
                            + [f"### {r['label']}\n\n{t}" for r, t in zip(records, tables,
                                                                         strict=True)])
    if json_out:
        json_out = Path(json_out)
        for r in records:
            suffix = "" if len(records) == 1 else "_" + "".join(
                c if c.isalnum() or c in "-_" else "-" for c in r["label"])
            r["plot"] = str(plot_error_vs_distance(
                r, json_out.with_name(json_out.stem + suffix + ".png")))
        write_bytes_atomic(json_out.with_suffix(".md"), (text + "\n").encode())
        write_json_atomic(json_out, record)
    return record, text
