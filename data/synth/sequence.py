"""Synthetic RGB-D sequences with exact poses: a camera moving near a staircase, written as a
sequence folder (:mod:`stairloc.inference.sequence`) with its truth.

World frame: x right, y forward, z up, floor at z = 0 (the renderer's). The renderer's camera
stays at y = 0, so a camera moving forward is rendered by moving the scene back: the frame's
pose ``world_T_camera`` is the camera's place in the fixed world of the staircase, exact.

Kinds: ``approach`` (walking towards an ascending flight, looking a little left and right),
``walk-by`` (passing a descending flight's brink sideways, looking at it), ``corridor``
(walking down a stair-free corridor past stair-like things: painted stripes, a shelf, a
railing, a bench; no node may come of it) and ``turn`` (turning on the spot from 50 deg left to
50 deg right, a little off the turning axis, as a robot's camera does: the ascending flight
ahead comes into view, crosses it and leaves).
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import cv2
import numpy as np
import yaml

from stairloc.data.synth.lookalikes import lookalike_groups
from stairloc.data.synth.raycast import Box, BoxGroup
from stairloc.data.synth.render import CameraSpec, render, render_scene
from stairloc.data.synth.scene import Light, Scene, SensorConfig
from stairloc.data.synth.staircase import StairSpec
from stairloc.inference.common.atomic import write_bytes_atomic
from stairloc.inference.common.errors import InputError
from stairloc.inference.geometry.gravity import matrix_to_quaternion

SEQUENCE_KINDS = ("approach", "walk-by", "corridor", "turn", "climb")
#: ``climb``: frames of the approach from the foot of an ascending flight between walls, then
#: (the robot has climbed it) frames from its landing looking back down over the brink.
CLIMB_TOP_PITCH_DEG = 25.0


def _poses(kind: str, n: int) -> list[tuple[float, float, float]]:
    """(x, y, yaw_deg) of the camera per frame, world frame."""
    out = []
    for k in range(n):
        s = k / max(n - 1, 1)
        if kind == "approach":
            out.append((0.2 * math.sin(3 * s), 1.6 * s, 6.0 * math.sin(5 * s)))
        elif kind == "corridor":
            out.append((0.15 * math.sin(4 * s), 1.8 * s, 8.0 * math.sin(3 * s)))
        elif kind == "turn":          # the camera 0.15 m ahead of the axis it turns about
            yaw = 50.0 - 100.0 * s
            out.append((-0.15 * math.sin(math.radians(yaw)),
                        0.15 * math.cos(math.radians(yaw)) - 0.15, yaw))
        else:
            out.append((-1.0 + 2.0 * s, 0.3 * s, -8.0 + 16.0 * s))
    return out


def sequence_stair(kind: str, variant: int | None = None) -> StairSpec:
    """The flight of a ``kind`` sequence: the fixed one, or for ``variant`` (a seed) one drawn
    around it (place +-0.4 m, yaw +-15 deg, rise 0.14-0.19 m, run 0.25-0.32 m, width 1.0-2.0 m,
    4-8 steps): the benchmark's scenes."""
    if kind in ("approach", "turn", "climb"):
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


def _climb_poses(stair: StairSpec, n: int) -> list[tuple[float, float, float, float, float]]:
    """(x, y, floor z, yaw_deg, pitch_down_deg) per frame of a ``climb``: the first half
    walking towards the flight's foot, the rest on its landing, 1.0 to 0.6 m beyond the brink,
    looking back down the run (world frame)."""
    bottom = n // 2
    out = [(x, y, 0.0, yaw, 8.0) for x, y, yaw in _poses("approach", bottom)]
    yaw_run = math.degrees(stair.yaw_rad)
    for k in range(n - bottom):
        s = k / max(n - bottom - 1, 1)
        local = np.array([0.15 * math.sin(3 * s), stair.length + 1.0 - 0.4 * s, 0.0])
        x, y, _ = stair.R @ local + stair.origin
        out.append((float(x), float(y), stair.n_steps * stair.rise,
                    yaw_run + 180.0 + 5.0 * math.sin(4 * s), CLIMB_TOP_PITCH_DEG))
    return out


def corridor_groups(variant: int | None = None) -> list[BoxGroup]:
    """A stair-free corridor 2.6 m wide (world frame) with look-alikes along it from 3 m on
    (the walk stops short of them): painted stripes at step spacing, a shelf, a railing and a
    bench, drawn with ``variant``'s seed."""
    rng = np.random.default_rng([0 if variant is None else variant, 99])
    walls = (Box((-1.45, -2.0, 0.0), (-1.3, 14.0, 2.6), "plaster", "wall"),
             Box((1.3, -2.0, 0.0), (1.45, 14.0, 2.6), "plaster", "wall"))
    groups = [BoxGroup(np.eye(3), np.zeros(3), walls)]
    for near_y, kind in zip((3.0, 4.2, 5.4, 6.6), rng.permutation(("stripes", "shelf", "railing",
                                                                   "bench")), strict=True):
        groups += lookalike_groups(str(kind), rng, near_y, float(rng.uniform(-0.5, 0.5)), "tiles")
    return groups


def _render_corridor(groups: list[BoxGroup], y: float, cam: CameraSpec, seed: int,
                     sensor: SensorConfig | None):
    """A frame of the corridor seen from ``y`` metres along it (the scene moved back)."""
    moved = tuple(BoxGroup(g.R, g.origin - np.array([0.0, y, 0.0]), g.boxes) for g in groups)
    light = Light(np.array([0.3, -0.5, 0.8]) / math.sqrt(0.98), 0.65, 0.35, 1.0)
    scene = Scene(None, moved, True, "tiles", light, cam, sensor or SensorConfig(), 0.0, seed,
                  0.0, 0.0, 0.0, "indoor")
    return render_scene(scene, clean=sensor is None)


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
    stair = sequence_stair(kind, variant) if kind != "corridor" else None
    corridor = corridor_groups(variant) if kind == "corridor" else None
    first_w, pose_lines = None, ["# timestamp tx ty tz qx qy qz qw (world_T_camera, world z up)"]
    poses = (_climb_poses(stair, n) if kind == "climb"
             else [(x, y, 0.0, yaw, 8.0) for x, y, yaw in _poses(kind, n)])
    floors = []
    for k, (x, y, floor, yaw, pitch) in enumerate(poses):
        cam = CameraSpec(height_m=CameraSpec().height_m + floor, yaw_deg=yaw, x_m=x,
                         pitch_down_deg=pitch)
        floors.append(floor)
        if stair is None:
            frame = _render_corridor(corridor, y, cam, seed + k, depth_sensor)
        else:
            moved = dataclasses.replace(stair, origin_xy=(stair.origin_xy[0],
                                                          stair.origin_xy[1] - y))
            frame = render(moved, cam, seed=seed + k, sensor=depth_sensor,
                           walls=kind == "climb")
        R = cam.world_R_camera
        position = np.array([x, y, cam.height_m])
        if first_w is None and stair is not None:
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
    stairs = []
    if stair is not None:
        nosing = stair.R[:, 0]
        ends = [stair.nosings_world()[i].mean(axis=0).tolist() for i in (0, -1)]
        bottom, top = ends if stair.direction == "up" else ends[::-1]
        stairs = [{"direction": stair.direction, "first_step_w_m": first_w.tolist(),
                   "yaw_deg": math.degrees(math.atan2(nosing[1], nosing[0])),
                   "rise_m": stair.rise, "run_m": stair.run, "width_m": stair.width,
                   "n_steps": stair.n_steps, "bottom_step_w_m": bottom, "top_step_w_m": top,
                   # The way the last frames see it: from its landing, a climb's goes down.
                   "direction_last_seen": "down" if kind == "climb" else stair.direction}]
    truth = {"kind": kind, "frames": n, "sensor": sensor,
             "world_frame": "x right, y forward, z up; floor z = 0", "stairs": stairs,
             "floor_z": floors}
    write_bytes_atomic(out / "truth.json", json.dumps(truth, indent=2).encode())
    return truth
