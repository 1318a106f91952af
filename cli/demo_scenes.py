"""The demo's scenes and report (``stairloc demo``, ``make demo``): render a few synthetic RGB-D
staircases, localize them, and compare each estimate with the scene's truth.

Runs on the base install (numpy, OpenCV, onnxruntime): the renderer is numpy ray casting and the
default line backend needs no weights. Writes each frame (RGB PNG, 16-bit depth PNG in mm,
intrinsics YAML), an overlay, and ``results.json`` under the output folder.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from stairloc.data.synth.render import CameraSpec, Frame, render
from stairloc.data.synth.staircase import StairSpec
from stairloc.data.synth.writers import depth_to_png_mm
from stairloc.inference.common.atomic import write_bytes_atomic, write_json_atomic
from stairloc.inference.geometry.fitting import wrap_axial_deg
from stairloc.inference.geometry.gravity import GroundFrame, ground_frame_from_gravity
from stairloc.inference.pipeline import Pipeline
from stairloc.inference.top_view import STAIR_COLOURS, TopViewStair, draw_top_view_grid
from stairloc.inference.visualize import draw_overlay, encode_png

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class DemoScene:
    name: str
    stair: StairSpec
    camera: CameraSpec


DEMO_SCENES = (
    DemoScene("up-2m-front", StairSpec("up", origin_xy=(0.0, 2.0)), CameraSpec()),
    DemoScene("up-3m-left-yaw15", StairSpec("up", origin_xy=(1.0, 3.0), yaw_rad=math.radians(15),
                                            width=1.5, n_steps=8), CameraSpec()),
    DemoScene("up-3m-pitched", StairSpec("up", origin_xy=(0.0, 3.0), rise=0.15, run=0.32),
              CameraSpec(pitch_down_deg=15.0)),
    DemoScene("down-2m-front", StairSpec("down", origin_xy=(0.0, 2.0)), CameraSpec()),
    DemoScene("down-3m-pitched", StairSpec("down", origin_xy=(-0.3, 3.0),
                                           yaw_rad=math.radians(-10)),
              CameraSpec(pitch_down_deg=15.0)),
)


def _truth(scene: DemoScene, frame: Frame) -> dict:
    first = frame.nosings_camera[0].mean(axis=0)
    # The scene's own yaw: stair yaw less camera yaw (both about world z; the demo has no roll).
    yaw = wrap_axial_deg(math.degrees(scene.stair.yaw_rad) - scene.camera.yaw_deg)
    return {"first_step_m": first.tolist(), "yaw_deg": yaw, "direction": scene.stair.direction,
            "rise_m": scene.stair.rise, "run_m": scene.stair.run, "width_m": scene.stair.width}


def _write_frame(folder: Path, frame: Frame) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    write_bytes_atomic(folder / "rgb.png", encode_png(frame.rgb[:, :, ::-1]))
    write_bytes_atomic(folder / "depth.png", depth_to_png_mm(frame.depth))
    i = frame.intrinsics
    write_bytes_atomic(folder / "intrinsics.yaml", yaml.safe_dump(
        {"fx": i.fx, "fy": i.fy, "cx": i.cx, "cy": i.cy, "width": i.width,
         "height": i.height}).encode())


def run_demo(out: str | Path, pipeline: Pipeline, seed: int = 0) -> list[dict]:
    """Render, localize and write every demo scene; returns one row per scene."""
    out = Path(out)
    rows, frames = [], []
    for k, scene in enumerate(DEMO_SCENES):
        frame = render(scene.stair, scene.camera, seed=seed + k)
        _write_frame(out / scene.name, frame)
        gframe = ground_frame_from_gravity(frame.gravity_camera, scene.camera.height_m)
        frames.append(gframe)
        result = pipeline.localize(frame.rgb, frame.depth, frame.intrinsics, frame=gframe)
        write_bytes_atomic(out / scene.name / "overlay.png",
                           encode_png(draw_overlay(frame.rgb, result, frame.intrinsics)))
        record = result.to_json()
        truth = _truth(scene, frame)
        row = {"scene": scene.name, "truth": truth, "estimate": record}
        write_json_atomic(out / scene.name / "result.json", row)
        rows.append(row)
    write_json_atomic(out / "results.json", {"line_backend": pipeline.lines.name,
                                             "scenes": rows})
    write_bytes_atomic(out / "top_view.png", encode_png(top_view(rows, frames)))
    return rows


def top_view(rows: list[dict], frames: list[GroundFrame] | None = None,
             panel_px: int = 320) -> np.ndarray:
    """BGR plots of the ground seen from above, one per scene at one scale
    (:func:`~stairloc.inference.top_view.draw_top_view_grid`): the true first-step nosing (thin
    line, ring) and the estimate (thick line, filled dot, its further nosings).
    ``frames``: each scene's ground frame (default: level cameras, the camera frame's x, z)."""
    panels = []
    for k, r in enumerate(rows):
        frame = frames[k] if frames is not None else GroundFrame(np.eye(3))
        colour = STAIR_COLOURS[k % len(STAIR_COLOURS)]
        t, e = r["truth"], r["estimate"]
        group = []
        if e.get("first_step_m"):
            group.append(TopViewStair.from_estimate(
                {**e, "width_m": e.get("width_m") or t.get("width_m")}, frame, r["scene"],
                colour))
        if t.get("first_step_m"):
            group.append(TopViewStair.from_estimate({**t, "run_m": None, "n_steps": 1}, frame,
                                                    r["scene"], colour, truth=True))
        panels.append((r["scene"], group))
    return draw_top_view_grid(panels, panel_px)


def format_table(rows: list[dict]) -> str:
    """Markdown table of estimate against truth (first step, yaw, direction, rise, run)."""
    head = ("| scene | detected | direction (true) | first-step error x, y, z (cm) | "
            "yaw error (deg) | rise / run (cm, true) | ms |")
    lines = [head, "|" + "---|" * 7]
    for r in rows:
        e, t = r["estimate"], r["truth"]
        if e["detected"]:
            err = np.subtract(e["first_step_m"], t["first_step_m"]) * 100
            dyaw = wrap_axial_deg(e["yaw_deg"] - t["yaw_deg"])
            rr = (f"{e['rise_m'] * 100:.1f} / {e['run_m'] * 100:.1f}" if e["rise_m"] is not None
                  else "- / -")
            lines.append(f"| {r['scene']} | yes | {e['direction']} ({t['direction']}) | "
                         f"{err[0]:+.1f}, {err[1]:+.1f}, {err[2]:+.1f} | {dyaw:+.2f} | "
                         f"{rr} ({t['rise_m'] * 100:.0f} / {t['run_m'] * 100:.0f}) | "
                         f"{e['timings_ms']['total']:.0f} |")
        else:
            lines.append(f"| {r['scene']} | no: {e['reason']} | - ({t['direction']}) | - | - | "
                         f"- | {e['timings_ms']['total']:.0f} |")
    return "\n".join(lines)
