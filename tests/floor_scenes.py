"""Analytic depth images of a floor that ends in an edge, for the brink tests.

Camera frame: OpenCV optical (x right, y down, z forward), metres; the ground frame is the
camera's gravity-aligned frame (x right, y down, z forward). A floor edge is the ground line
``ahead = edge_m``, where ``ahead = z cos(yaw) - x sin(yaw)``: its direction on the ground is
(cos yaw, sin yaw) in (x, z), the stair yaw's convention. ``along = x cos(yaw) + z sin(yaw)``
measures positions along it.
"""

from __future__ import annotations

import math

import numpy as np

from stairloc.inference.geometry.camera import Intrinsics, project
from stairloc.inference.geometry.gravity import ground_frame_from_gravity

INTR = Intrinsics(525.0, 525.0, 319.5, 239.5, 640, 480)


def camera_frame(pitch_deg: float, height_m: float | None):
    """Camera pitched down by ``pitch_deg``, ``height_m`` above the floor."""
    t = math.radians(pitch_deg)
    return ground_frame_from_gravity(np.array([0.0, math.cos(t), math.sin(t)]), height_m)


def _ground_rays(frame, intr: Intrinsics = INTR) -> np.ndarray:
    """Every pixel's ray (z = 1 in the camera) in ground coordinates, (H, W, 3)."""
    v, u = np.mgrid[0:intr.height, 0:intr.width].astype(np.float64)
    rays = np.stack([(u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy, np.ones_like(u)], -1)
    return frame.to_ground(rays.reshape(-1, 3)).reshape(rays.shape)


def floor_depth(frame, edge_m: float, beyond: str, drop_m: float = 0.5, yaw_deg: float = 0.0,
                max_range_m: float = 10.0, width_m: float | None = None,
                centre_m: float = 0.0, intr: Intrinsics = INTR, side_walls: bool = False
                ) -> np.ndarray:
    """z-depth of a floor (the camera ``frame.camera_height_m`` above it) whose edge is the
    ground line at ``edge_m`` ahead, turned by ``yaw_deg``. Beyond the edge: a floor
    ``drop_m`` lower ("drop"), nothing ("void"), or a wall ("wall"). With ``width_m``, the
    edge is an opening that wide centred at ``centre_m`` along it (a stairwell): beside it the
    floor goes on; ``side_walls``: the opening is a pit with vertical walls at its sides (a
    ray that enters it sees the side wall where it meets it before the lower floor), else rays
    into it see the lower floor however far beside the opening that is. ``intr``: the camera
    (640x480 by default)."""
    h = frame.camera_height_m
    g = _ground_rays(frame, intr)
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    with np.errstate(divide="ignore", invalid="ignore"):
        t_floor = np.where(g[..., 1] > 0, h / g[..., 1], np.inf)
        ahead = (g[..., 2] * c - g[..., 0] * s) * t_floor
        past = ahead > edge_m
        if width_m is not None:
            along = (g[..., 0] * c + g[..., 2] * s) * t_floor
            past &= np.abs(along - centre_m) <= width_m / 2
        z = np.where(past, np.nan, t_floor)
        if beyond == "drop":
            t_low = np.where(g[..., 1] > 0, (h + drop_m) / g[..., 1], np.inf)
            if width_m is not None and side_walls:
                rate = g[..., 0] * c + g[..., 2] * s          # along per unit of ray
                side = centre_m + np.sign(rate) * width_m / 2
                t_side = np.where(rate != 0, side / rate, np.inf)
                t_low = np.where((t_side > t_floor) & (t_side < t_low), t_side, t_low)
            z = np.where(np.isnan(z), t_low, z)
        elif beyond == "wall":
            t_wall = edge_m / (g[..., 2] * c - g[..., 0] * s)
            z = np.where(np.isnan(z) & (t_wall > 0), t_wall, z)
    z = np.where(np.isfinite(z) & (z <= max_range_m), z, 0.0)
    return z.astype(np.float32)


def edge_points(frame, edge_m: float, yaw_deg: float, along_m: np.ndarray) -> np.ndarray:
    """Points of the floor edge at positions ``along_m`` along it, camera frame (N, 3)."""
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    a = np.asarray(along_m, dtype=np.float64)
    g = np.column_stack((a * c - edge_m * s, np.full(len(a), frame.camera_height_m),
                         a * s + edge_m * c))
    return frame.to_camera(g)


def edge_row(frame, edge_m: float, u: float) -> float:
    """Image row of the floor edge's point seen in column ``u`` (no yaw)."""
    h = frame.camera_height_m
    for x in np.linspace(-3, 3, 601):
        p = frame.to_camera(np.array([[x, h, edge_m]]))
        if abs(project(p, INTR)[0, 0] - u) < 1.0:
            return float(project(p, INTR)[0, 1])
    raise AssertionError("column not on the edge")


def boxes_depth(frame, boxes: list[tuple[float, float, float, float, float, float]],
                yaw_deg: float = 0.0, intr: Intrinsics = INTR,
                max_range_m: float = 10.0) -> np.ndarray:
    """z-depth of a floor with solid boxes on it, each (ahead0, ahead1, along0, along1,
    bottom, top): metres ahead and along (see the module docstring, turned by ``yaw_deg``)
    and heights above the floor, cast by the synthetic renderer's ray caster
    (:func:`stairloc.data.synth.raycast.cast`). An ascending flight is one box per step, each
    one rise taller and starting one run farther (:func:`flight_boxes`)."""
    from stairloc.data.synth.raycast import Box, BoxGroup, cast

    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    # The renderer's world: x right, y forward (ground z), z up; a box's own axes are
    # (along, ahead, up), turned by the yaw.
    world_R_ground = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
    group = BoxGroup(np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]), np.zeros(3),
                     tuple(Box((l0, a0, b0), (l1, a1, b1)) for a0, a1, l0, l1, b0, b1 in boxes))
    hits = cast(intr.K, intr.width, intr.height, world_R_ground @ frame.R.T,
                np.array([0.0, 0.0, frame.camera_height_m]), [group], floor_z=0.0)
    z = hits.depth
    z = np.where((z > 0) & (z <= max_range_m), z, 0.0)
    return z.astype(np.float32)


def flight_boxes(first_m: float, rise_m: float, run_m: float, n_steps: int,
                 width_m: float = 1.2, landing_m: float = 1.0
                 ) -> list[tuple[float, float, float, float, float, float]]:
    """An ascending flight's steps as :func:`boxes_depth` boxes: its first riser at
    ``first_m`` ahead, centred along, a landing ``landing_m`` deep at the top."""
    end = first_m + n_steps * run_m + landing_m
    return [(first_m + k * run_m, end, -width_m / 2, width_m / 2, 0.0, (k + 1) * rise_m)
            for k in range(n_steps)]


def demo_frame(name: str):
    """The ``make demo`` scene ``name`` rendered as the demo does, and its gravity-aligned
    frame with the camera height: (Frame, GroundFrame)."""
    from stairloc.cli.demo_scenes import DEMO_SCENES
    from stairloc.data.synth.render import render

    k, scene = next((k, s) for k, s in enumerate(DEMO_SCENES) if s.name == name)
    f = render(scene.stair, scene.camera, seed=k)
    return f, ground_frame_from_gravity(f.gravity_camera, scene.camera.height_m)
