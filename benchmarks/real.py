"""``stairloc bench real``: the cascade on a folder of real RGB-D frames, scored against truth where
it is known.

Real sensor depth (holes, edges smeared by the stereo matcher or by multipath) is what the robot
sees; renders alone hide what it does to the geometry. The folder is laid out like
``../shared/datasets/real-rgbd/*``:

- ``NNNN_rgb.png`` and ``NNNN_depth.png`` (depth in units of ``depth_scale`` metres, 0 = none),
  aligned; ``intrinsics.yaml`` (any layout ``stairloc localize`` reads) for all of them;
- optional ``NNNN_gravity.txt``: ``gx,gy,gz``, gravity (down) in the camera frame (OpenCV
  optical), e.g. from the rig's IMU;
- optional ``truth.json``: ``{"NNNN": {"direction": "up", "rise_m": 0.17, "run_m": 0.28,
  "flight": "A"}}``, every key optional; frames of one ``flight`` show the same staircase, so
  their estimates should agree.

By default the pipeline gets no gravity, so the frames also test gravity from the scene, and its
angle to ``NNNN_gravity.txt`` is reported; ``use_gravity`` gives each frame its file instead.
Per frame: detected, direction (right or not), rise, run, the step diagonal sqrt(rise^2 + run^2)
(plausible in :data:`DIAGONAL_RANGE_M`), yaw, where gravity came from and its error. Per flight:
the range (max - min) of yaw, rise and run over its detected frames.
"""

from __future__ import annotations

import json
import math
import re
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from stairloc import __version__
from stairloc.benchmarks.machine import machine_record
from stairloc.inference.common.atomic import write_bytes_atomic, write_json_atomic
from stairloc.inference.common.errors import InputError
from stairloc.inference.frames import parse_vector, read_depth, read_intrinsics, read_rgb
from stairloc.inference.geometry.camera import Intrinsics
from stairloc.inference.geometry.gravity import assumed_ground_frame, ground_frame_from_gravity
from stairloc.inference.pipeline import Pipeline

#: Step diagonals (metres) of stairs people build: rise 0.10-0.20 m with run 0.22-0.36 m.
DIAGONAL_RANGE_M = (0.26, 0.42)
DIRECTIONS = ("up", "down")
_FRAME = re.compile(r"^(\d+)_rgb\.png$")


@dataclass(frozen=True)
class RealFrame:
    """One frame of the folder: its files, the gravity file's vector (camera frame) and truth."""

    name: str
    rgb: Path
    depth: Path
    gravity: np.ndarray | None
    truth: dict[str, Any]


def _read_truth(path: Path) -> dict[str, dict[str, Any]]:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise InputError(f"{path}: not readable as JSON ({exc})") from None
    if not isinstance(data, dict) or not all(isinstance(v, dict) for v in data.values()):
        raise InputError(f"{path}: expected {{\"NNNN\": {{\"direction\", \"rise_m\", \"run_m\", "
                         f"\"flight\"}}}}")
    for name, t in data.items():
        if "direction" in t and t["direction"] not in DIRECTIONS:
            raise InputError(f"{path}: {name}.direction: expected up or down, got "
                             f"{t['direction']!r}")
        for key in ("rise_m", "run_m"):
            if key in t and not (isinstance(t[key], (int, float)) and 0 < t[key] < 1):
                raise InputError(f"{path}: {name}.{key}: expected metres in (0, 1), got "
                                 f"{t[key]!r}")
    return data


def find_frames(folder: str | Path) -> tuple[Intrinsics, list[RealFrame]]:
    """The folder's intrinsics and frames (sorted by name); InputError naming what is missing."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(f"--data {folder}: no such folder")
    names = sorted(m.group(1) for p in folder.iterdir() if (m := _FRAME.match(p.name)))
    if not names:
        raise InputError(f"--data {folder}: no NNNN_rgb.png frames in it")
    intr = read_intrinsics(folder / "intrinsics.yaml")
    truth_file = folder / "truth.json"
    truth = _read_truth(truth_file) if truth_file.is_file() else {}
    unknown = sorted(set(truth) - set(names))
    if unknown:
        raise InputError(f"{truth_file}: frame {unknown[0]} has no {unknown[0]}_rgb.png")
    frames = []
    for name in names:
        depth = folder / f"{name}_depth.png"
        if not depth.is_file():
            raise InputError(f"{depth}: no such file (each NNNN_rgb.png needs its depth)")
        gfile = folder / f"{name}_gravity.txt"
        gravity = (parse_vector(gfile.read_text().strip(), 3, str(gfile))
                   if gfile.is_file() else None)
        frames.append(RealFrame(name, folder / f"{name}_rgb.png", depth, gravity,
                                truth.get(name, {})))
    return intr, frames


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    c = float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)))
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))


def score_frame(pipeline: Pipeline, frame: RealFrame, intr: Intrinsics, use_gravity: bool,
                depth_scale: float, camera_height_m: float | None = None) -> dict[str, Any]:
    """One frame's row: what the pipeline reported, against the files' gravity and truth."""
    rgb, depth = read_rgb(frame.rgb), read_depth(frame.depth, depth_scale)
    ground = (ground_frame_from_gravity(frame.gravity, camera_height_m)
              if use_gravity and frame.gravity is not None
              else assumed_ground_frame(camera_height_m))
    t0 = time.perf_counter()
    rec = pipeline.localize(rgb, depth, intr, frame=ground).to_json()
    ms = (time.perf_counter() - t0) * 1e3
    truth = frame.truth
    row: dict[str, Any] = {
        "frame": frame.name, "detected": rec["detected"], "reason": rec["reason"],
        "direction": rec["direction"], "rise_m": rec["rise_m"], "run_m": rec["run_m"],
        "yaw_deg": rec["yaw_deg"], "n_steps": rec["n_steps"],
        "gravity_source": rec["gravity_source"], "gravity_camera": rec["gravity_camera"],
        "gravity_err_deg": (_angle_deg(rec["gravity_camera"], frame.gravity)
                            if frame.gravity is not None else None),
        "truth": truth, "ms": ms}
    rise, run = rec["rise_m"], rec["run_m"]
    row["diagonal_m"] = math.hypot(rise, run) if rise is not None and run is not None else None
    row["diagonal_plausible"] = (row["diagonal_m"] is not None and
                                 DIAGONAL_RANGE_M[0] <= row["diagonal_m"] <= DIAGONAL_RANGE_M[1])
    if "direction" in truth:
        row["direction_right"] = rec["direction"] == truth["direction"]
        row["direction_wrong_way"] = rec["direction"] in DIRECTIONS and not row["direction_right"]
    for key in ("rise_m", "run_m"):
        if key in truth and rec[key] is not None:
            row[f"{key[:-2]}_err_m"] = rec[key] - truth[key]
    return row


def _range(values: list[float]) -> float | None:
    return float(max(values) - min(values)) if len(values) > 1 else None


def flight_spreads(rows: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per flight of the truth: frames, detected, and the range of yaw, rise and run."""
    out: dict[str, dict[str, Any]] = {}
    for flight in sorted({r["truth"]["flight"] for r in rows if "flight" in r["truth"]}):
        of = [r for r in rows if r["truth"].get("flight") == flight]
        det = [r for r in of if r["detected"]]
        out[flight] = {
            "frames": len(of), "detected": len(det),
            "yaw_range_deg": _range([r["yaw_deg"] for r in det]),
            "rise_range_m": _range([r["rise_m"] for r in det if r["rise_m"] is not None]),
            "run_range_m": _range([r["run_m"] for r in det if r["run_m"] is not None])}
    return out


def summarize(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Counts over every frame (direction ones over the frames whose truth has a direction)."""
    det = [r for r in rows if r["detected"]]
    known = [r for r in rows if "direction_right" in r]
    gerr = [r["gravity_err_deg"] for r in rows if r["gravity_err_deg"] is not None]
    rise_err = [abs(r["rise_err_m"]) for r in rows if "rise_err_m" in r]
    run_err = [abs(r["run_err_m"]) for r in rows if "run_err_m" in r]

    def med(v: list[float]) -> float | None:
        return float(np.median(v)) if v else None

    return {"frames": len(rows), "detected": len(det),
            "with_direction_truth": len(known),
            "direction_right": sum(r["direction_right"] for r in known),
            "direction_wrong_way": sum(r["direction_wrong_way"] for r in known),
            "diagonal_plausible": sum(r["diagonal_plausible"] for r in rows),
            "gravity_err_median_deg": med(gerr), "gravity_err_max_deg": max(gerr, default=None),
            "rise_abs_err_median_m": med(rise_err), "run_abs_err_median_m": med(run_err),
            "gravity_sources": {s: sum(r["gravity_source"] == s for r in rows)
                                for s in sorted({r["gravity_source"] for r in rows})}}


def _cm(v: float | None) -> str:
    return "-" if v is None else f"{v * 100:.1f}"


def format_table(record: dict[str, Any]) -> str:
    """Markdown: one row per frame, then the totals and the flights' spreads."""
    lines = ["| frame | detected | direction (true) | rise / run cm (true) | diagonal cm | "
             "yaw deg | gravity (error deg) | ms |", "|" + "---|" * 8]
    for r in record["rows"]:
        t = r["truth"]
        true_rr = (f" ({_cm(t.get('rise_m'))} / {_cm(t.get('run_m'))})"
                   if "rise_m" in t or "run_m" in t else "")
        gerr = f" ({r['gravity_err_deg']:.1f})" if r["gravity_err_deg"] is not None else ""
        lines.append(
            f"| {r['frame']} | {'yes' if r['detected'] else 'no: ' + str(r['reason'])} | "
            f"{r['direction'] or '-'} ({t.get('direction', '?')}) | "
            f"{_cm(r['rise_m'])} / {_cm(r['run_m'])}{true_rr} | {_cm(r['diagonal_m'])} | "
            f"{'-' if r['yaw_deg'] is None else format(r['yaw_deg'], '.1f')} | "
            f"{r['gravity_source']}{gerr} | {r['ms']:.0f} |")
    s = record["summary"]
    lo, hi = DIAGONAL_RANGE_M
    lines += ["", f"detected {s['detected']}/{s['frames']}; direction right "
              f"{s['direction_right']}/{s['with_direction_truth']}, the wrong way "
              f"{s['direction_wrong_way']}; step diagonal in {lo * 100:.0f}-{hi * 100:.0f} cm "
              f"{s['diagonal_plausible']}/{s['frames']}; gravity "
              + ", ".join(f"{k} {v}" for k, v in s["gravity_sources"].items())
              + (f", error median {s['gravity_err_median_deg']:.1f} deg, max "
                 f"{s['gravity_err_max_deg']:.1f}" if s["gravity_err_median_deg"] is not None
                 else "")]
    for flight, f in record["flights"].items():
        lines.append(f"flight {flight}: detected {f['detected']}/{f['frames']}; range yaw "
                     f"{'-' if f['yaw_range_deg'] is None else format(f['yaw_range_deg'], '.1f')}"
                     f" deg, rise {_cm(f['rise_range_m'])} cm, run {_cm(f['run_range_m'])} cm")
    return "\n".join(lines)


def bench_real(pipeline: Pipeline, folder: str | Path, use_gravity: bool = False,
               depth_scale: float = 0.001, camera_height_m: float | None = None,
               json_out: str | Path | None = None) -> tuple[dict[str, Any], str]:
    """Score every frame of ``folder``; write the JSON (and the markdown beside it)."""
    intr, frames = find_frames(folder)
    rows = [score_frame(pipeline, f, intr, use_gravity, depth_scale, camera_height_m)
            for f in frames]
    record = {"data": str(folder), "gravity_given": use_gravity, "rows": rows,
              "summary": summarize(rows), "flights": flight_spreads(rows),
              "models": pipeline.models_record(),
              "machine": machine_record(),
              "version": __version__}
    table = format_table(record)
    if json_out:
        json_out = Path(json_out)
        write_bytes_atomic(json_out.with_suffix(".md"), (table + "\n").encode())
        write_json_atomic(json_out, record)
    return record, table
