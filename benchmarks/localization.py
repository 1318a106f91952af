"""``stairloc bench localization``: the paper's Table I on synthetic frames with exact truth.

Configurations ``1m-front 3m-front 3m-left 3m-right 5m-front 5m-left 5m-right`` ("dist" = the
first nosing's distance along the level camera's z; "left" = the camera 1 m to the left of the
staircase, which then stands at camera x = +1 m), each for the indoor and the outdoor scene
configs, upstairs and downstairs, with a level camera and with the camera pitched down 15 deg
(the true gravity is given to the pipeline); plus scenes without stairs. Each frame is a fresh
seed. Errors are estimate - truth in the camera frame; yaw errors wrapped to (-90, 90].
Statistics are over frames where a staircase was reported with its first step within 0.5 m of
the truth; the others are misses. Truth comes from the scene model (data/synth/truth.py).
"""

from __future__ import annotations

import itertools
import logging
import platform
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from tqdm import tqdm

from stairloc import __version__
from stairloc.data.synth.render import Frame, render_scene
from stairloc.data.synth.scene import SynthConfig, load_synth_config, sample_scene
from stairloc.inference.atomic import write_bytes_atomic, write_json_atomic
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


def _wrap_deg(a: float) -> float:
    w = (a + 90.0) % 180.0 - 90.0
    return 90.0 if w == -90.0 else w


def _roi_from_truth(frame: Frame, margin: float = 0.05) -> tuple[int, int, int, int] | None:
    s = frame.truth["stair"]
    if not s or not s["bbox_xyxy"]:
        return None
    return box_to_roi(s["bbox_xyxy"], margin, frame.intrinsics.width, frame.intrinsics.height)


def score_frame(pipeline: Pipeline, frame: Frame, gt_roi: bool) -> FrameScore:
    """Run the pipeline on one frame (the true gravity and camera height given) and score it."""
    cam = frame.camera
    gframe = ground_frame_from_gravity(frame.gravity_camera, cam.height_m)
    roi = _roi_from_truth(frame) if gt_roi else None
    res = pipeline.localize(frame.rgb, frame.depth, frame.intrinsics, frame=gframe, roi=roi)
    ms = res.timings_ms["total"]
    truth = frame.truth["stair"]
    e = res.estimate
    if truth is None or e is None:
        return FrameScore(False, e is not None, None, None, None, None, None, None, None, ms)
    first_err = np.asarray(e.first_step_m) - np.asarray(truth["first_step_m"])
    if np.linalg.norm(first_err) > MATCH_RADIUS_M:
        return FrameScore(False, True, None, None, None, None, None, None, None, ms)
    mean_err = (np.asarray(e.position_m) - np.asarray(truth["position_m"])
                if truth["position_m"] is not None else None)
    two = truth["n_visible_nosings"] >= 2
    return FrameScore(
        True, True, e.direction == truth["direction"], mean_err, first_err,
        _wrap_deg(e.yaw_deg - truth["yaw_deg"]),
        (e.rise_m - truth["rise_m"]) if two and e.rise_m is not None else None,
        (e.run_m - truth["run_m"]) if two and e.run_m is not None else None,
        (e.width_m - truth["width_m"]) if e.width_m is not None else None, ms)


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


def summarize(name: str, scene: str, direction: str, camera: str,
              scores: list[FrameScore]) -> dict[str, Any]:
    det = [s for s in scores if s.detected]
    return {
        "name": name, "scene": scene, "direction": direction, "camera": camera,
        "frames": len(scores), "detected": len(det),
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
        "ms_per_frame": float(np.mean([s.ms for s in scores])) if scores else None,
    }


@dataclass(frozen=True)
class BenchSpec:
    frames: int = 10
    quick: bool = False
    gt_roi: bool = False
    no_stair_frames: int | None = None
    seed: int = 1000
    placements: tuple[str, ...] | None = None


def run_benchmark(pipeline: Pipeline, spec: BenchSpec, scene_configs: dict[str, SynthConfig],
                  models: dict[str, Any]) -> dict[str, Any]:
    """Render and score every configuration; returns the JSON record."""
    names = spec.placements or (QUICK if spec.quick else tuple(PLACEMENTS))
    scenes = ("indoor",) if spec.quick else tuple(scene_configs)
    cameras = (("level", 0.0),) if spec.quick else (("level", 0.0), ("pitched", PITCHED_DEG))
    jobs = [(n, sc, d, c) for n in names for sc in scenes for d in ("up", "down")
            for c in cameras]
    configs = []
    seed = spec.seed
    t0 = time.perf_counter()
    bar = tqdm(total=len(jobs) * spec.frames, desc="bench", unit="frame", disable=None)
    for name, scene_name, direction, (cam_name, pitch) in jobs:
        dist, lateral = PLACEMENTS[name]
        cfg = replace(scene_configs[scene_name], yaw_deg=(-10.0, 10.0), pitch_deg=(pitch, pitch))
        scores = []
        for _ in range(spec.frames):
            scene = sample_scene(cfg, seed, direction=direction, distance_m=dist,
                                 lateral_m=lateral, pitch_deg=pitch, with_stairs=True)
            scores.append(score_frame(pipeline, render_scene(scene), spec.gt_roi))
            seed += 1
            bar.update(1)
        configs.append(summarize(name, scene_name, direction, cam_name, scores))
    bar.close()
    n_free = spec.no_stair_frames if spec.no_stair_frames is not None else (
        2 if spec.quick else 2 * spec.frames * len(scenes))
    fp = 0
    for k in range(n_free):
        scene_name = scenes[k % len(scenes)]
        scene = sample_scene(scene_configs[scene_name], seed, with_stairs=False)
        seed += 1
        fp += score_frame(pipeline, render_scene(scene), False).reported
    return {
        "configs": configs,
        "no_stair_frames": n_free,
        "false_positive_rate": fp / n_free if n_free else None,
        "gt_roi": spec.gt_roi,
        "models": models,
        "wall_s": time.perf_counter() - t0,
        "machine": {"python": platform.python_version(), "cpu": platform.processor()
                    or platform.machine(), "cores": _cores()},
        "version": __version__,
    }


def _cores() -> int:
    import os

    return os.cpu_count() or 1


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
    lines.append(f"False positives on {record['no_stair_frames']} stair-free frames: "
                 f"{'-' if fpr is None else f'{100 * fpr:.0f}%'}; line backend "
                 f"{record['models'].get('lines')}; gt-roi {record['gt_roi']}.")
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


def bench_localization(pipeline: Pipeline, spec: BenchSpec, json_out: str | Path | None,
                       models: dict[str, Any]) -> tuple[dict[str, Any], str]:
    """Run, write the JSON (and the plot beside it), return (record, markdown table)."""
    scene_configs = {"indoor": load_synth_config("indoor"),
                     "outdoor": load_synth_config("outdoor")}
    record = run_benchmark(pipeline, spec, scene_configs, models)
    table = markdown_table(record)
    if json_out:
        json_out = Path(json_out)
        plot = plot_error_vs_distance(record, json_out.with_suffix(".png"))
        record["plot"] = str(plot)
        write_bytes_atomic(json_out.with_suffix(".md"), (table + "\n").encode())
        write_json_atomic(json_out, record)
    return record, table
