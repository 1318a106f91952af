"""Synthetic RGB-D sequences with exact poses: a camera moving near a staircase, written as a
sequence folder (:mod:`stairloc.inference.sequence`) with its truth.

World frame: x right, y forward, z up, floor at z = 0 (the renderer's). The renderer's camera
stays at y = 0, so a camera moving forward is rendered by moving the scene back: the frame's
pose ``world_T_camera`` is the camera's place in the fixed world of the staircase, exact.

Kinds: ``approach`` (walking towards an ascending flight, looking a little left and right) and
``walk-by`` (passing a descending flight's brink sideways, looking at it).
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import cv2
import numpy as np
import yaml

from stairloc.data.synth.render import CameraSpec, render
from stairloc.data.synth.scene import SensorConfig
from stairloc.data.synth.staircase import StairSpec
from stairloc.inference.common.atomic import write_bytes_atomic
from stairloc.inference.common.errors import InputError
from stairloc.inference.geometry.gravity import matrix_to_quaternion

SEQUENCE_KINDS = ("approach", "walk-by")


def _poses(kind: str, n: int) -> list[tuple[float, float, float]]:
    """(x, y, yaw_deg) of the camera per frame, world frame."""
    out = []
    for k in range(n):
        s = k / max(n - 1, 1)
        if kind == "approach":
            out.append((0.2 * math.sin(3 * s), 1.6 * s, 6.0 * math.sin(5 * s)))
        else:
            out.append((-1.0 + 2.0 * s, 0.3 * s, -8.0 + 16.0 * s))
    return out


def sequence_stair(kind: str, variant: int | None = None) -> StairSpec:
    """The flight of a ``kind`` sequence: the fixed one, or for ``variant`` (a seed) one drawn
    around it (place +-0.4 m, yaw +-15 deg, rise 0.14-0.19 m, run 0.25-0.32 m, width 1.0-2.0 m,
    4-8 steps): the benchmark's scenes."""
    if kind == "approach":
        stair = StairSpec("up", origin_xy=(0.2, 3.8), yaw_rad=math.radians(10))
    else:
        stair = StairSpec("down", origin_xy=(0.0, 2.6), yaw_rad=math.radians(-5))
    if variant is None:
        return stair
    rng = np.random.default_rng([variant, SEQUENCE_KINDS.index(kind)])
    x, y = stair.origin_xy
    return dataclasses.replace(
        stair, origin_xy=(x + rng.uniform(-0.4, 0.4), y + rng.uniform(-0.4, 0.4)),
        yaw_rad=stair.yaw_rad + math.radians(rng.uniform(-15, 15)),
        rise=rng.uniform(0.14, 0.19), run=rng.uniform(0.25, 0.32), width=rng.uniform(1.0, 2.0),
        n_steps=int(rng.integers(4, 9)))


#: Depth of a sequence's frames: exact, or a sensor model's (:class:`SensorConfig`).
SEQUENCE_SENSORS = ("exact", "analytic", "stereo")


def write_sequence(out: str | Path, kind: str = "approach", n: int = 8, fps: float = 10.0,
                   seed: int = 0, variant: int | None = None, sensor: str = "exact") -> dict:
    """Render ``n`` frames of a ``kind`` sequence into ``out`` (rgb/, depth/ in mm,
    intrinsics.yaml, poses.txt in the TUM format, truth.json); returns the truth. ``variant``:
    the flight drawn with that seed (:func:`sequence_stair`) instead of the fixed one;
    ``sensor``: the depth, exact or a sensor model's (:data:`SEQUENCE_SENSORS`)."""
    if sensor not in SEQUENCE_SENSORS:
        raise InputError(f"--sensor {sensor}: expected one of {', '.join(SEQUENCE_SENSORS)}")
    depth_sensor = None if sensor == "exact" else SensorConfig(model=sensor)
    if kind not in SEQUENCE_KINDS:
        raise InputError(f"--sequence {kind}: expected one of {', '.join(SEQUENCE_KINDS)}")
    if n < 2:
        raise InputError(f"--n {n}: a sequence needs at least 2 frames")
    out = Path(out)
    stair = sequence_stair(kind, variant)
    first_w, pose_lines = None, ["# timestamp tx ty tz qx qy qz qw (world_T_camera, world z up)"]
    for k, (x, y, yaw) in enumerate(_poses(kind, n)):
        cam = CameraSpec(yaw_deg=yaw, x_m=x, pitch_down_deg=8.0)
        moved = dataclasses.replace(stair, origin_xy=(stair.origin_xy[0],
                                                      stair.origin_xy[1] - y))
        frame = render(moved, cam, seed=seed + k, sensor=depth_sensor)
        R = cam.world_R_camera
        position = np.array([x, y, cam.height_m])
        if first_w is None:
            first_w = R @ np.asarray(frame.truth["stair"]["first_step_m"]) + position
        t = k / fps
        stem = f"{t:.6f}"
        _, rgb = cv2.imencode(".png", frame.rgb[:, :, ::-1])
        _, depth = cv2.imencode(".png", np.round(frame.depth * 1000).astype(np.uint16))
        write_bytes_atomic(out / "rgb" / f"{stem}.png", rgb.tobytes())
        write_bytes_atomic(out / "depth" / f"{stem}.png", depth.tobytes())
        q = matrix_to_quaternion(R)
        pose_lines.append(f"{t:.6f} " + " ".join(f"{v:.9f}" for v in (*position, *q)))
        intr = frame.intrinsics
    write_bytes_atomic(out / "intrinsics.yaml", yaml.safe_dump(
        {"fx": intr.fx, "fy": intr.fy, "cx": intr.cx, "cy": intr.cy, "width": intr.width,
         "height": intr.height}).encode())
    write_bytes_atomic(out / "poses.txt", ("\n".join(pose_lines) + "\n").encode())
    nosing = stair.R[:, 0]
    truth = {"kind": kind, "frames": n, "sensor": sensor,
             "world_frame": "x right, y forward, z up; floor z = 0",
             "stairs": [{"direction": stair.direction, "first_step_w_m": first_w.tolist(),
                         "yaw_deg": math.degrees(math.atan2(nosing[1], nosing[0])),
                         "rise_m": stair.rise, "run_m": stair.run, "width_m": stair.width}]}
    write_bytes_atomic(out / "truth.json", json.dumps(truth, indent=2).encode())
    return truth
