"""A minimal RGB-D render of a staircase scene: exact depth, Lambert-shaded colour, the truth.

World frame W: x right, y forward, z up (metres), floor at z = 0; camera OpenCV optical. This
renders flat-shaded faces with a little texture noise; enough for line detectors to see the
nosings, and deterministic for a given seed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from stairloc.data.synth.raycast import cast, level_camera_rotation
from stairloc.data.synth.staircase import FLOOR, LOWER_FLOOR, RISER, TREAD, WALL, StairSpec
from stairloc.data.synth.visibility import visible_part
from stairloc.inference.geometry.camera import Intrinsics

#: Albedo (RGB, 0..1) per material id.
_ALBEDO = {FLOOR: (0.55, 0.52, 0.48), TREAD: (0.62, 0.60, 0.57), RISER: (0.62, 0.60, 0.57),
           WALL: (0.70, 0.68, 0.62), LOWER_FLOOR: (0.36, 0.37, 0.40)}

#: RealSense D455 colour stream at 640x480 (typical factory calibration).
D455_640x480 = Intrinsics(fx=382.0, fy=382.0, cx=320.0, cy=240.0, width=640, height=480)


@dataclass(frozen=True)
class CameraSpec:
    """Camera above the world origin looking along +y. Metres and degrees."""

    height_m: float = 0.7
    pitch_down_deg: float = 0.0
    roll_deg: float = 0.0
    yaw_deg: float = 0.0
    x_m: float = 0.0
    intrinsics: Intrinsics = D455_640x480

    @property
    def world_R_camera(self) -> np.ndarray:
        return level_camera_rotation(math.radians(self.yaw_deg), math.radians(self.pitch_down_deg),
                                     math.radians(self.roll_deg))

    @property
    def position(self) -> np.ndarray:
        return np.array([self.x_m, 0.0, self.height_m])

    @property
    def gravity_camera(self) -> np.ndarray:
        """Gravity (down) in the camera frame."""
        return self.world_R_camera.T @ np.array([0.0, 0.0, -1.0])

    def to_camera(self, points_w: np.ndarray) -> np.ndarray:
        return (np.asarray(points_w) - self.position) @ self.world_R_camera


@dataclass
class Frame:
    """One rendered frame and its truth (camera frame, metres)."""

    rgb: np.ndarray                    # (H, W, 3) uint8
    depth: np.ndarray                  # (H, W) float32 metres, 0 = no surface
    intrinsics: Intrinsics
    nosings_camera: np.ndarray         # (M, 2, 3) every nosing's end points, nearest first
    visible_segments: list[np.ndarray]  # image segments [u0, v0, u1, v1] of visible nosings
    visible_points: list[np.ndarray]   # their visible 3D samples
    gravity_camera: np.ndarray


def render(stair: StairSpec, camera: CameraSpec = CameraSpec(), seed: int = 0,
           light_dir_w: tuple[float, float, float] = (0.3, -0.5, 0.8)) -> Frame:
    intr = camera.intrinsics
    hits = cast(intr.K, intr.width, intr.height, camera.world_R_camera, camera.position,
                stair.boxes(), floor_z=0.0 if stair.direction == "up" else None)
    light = np.asarray(light_dir_w, dtype=np.float64)
    light /= np.linalg.norm(light)
    albedo = np.zeros(hits.material.shape + (3,))
    for mat, colour in _ALBEDO.items():
        albedo[hits.material == mat] = colour
    lambert = np.clip(hits.normal @ light, 0.0, 1.0)
    rng = np.random.default_rng(seed)
    shade = albedo * (0.35 + 0.65 * lambert)[..., None]
    shade += rng.normal(0.0, 0.015, shade.shape)
    shade[hits.material < 0] = (0.8, 0.85, 0.95)
    rgb = np.clip(shade * 255.0, 0, 255).astype(np.uint8)

    nos_c = camera.to_camera(stair.nosings_world().reshape(-1, 3)).reshape(-1, 2, 3)
    segs, pts = [], []
    for a, b in nos_c:
        vis = visible_part(a, b, hits.depth, intr)
        if vis is not None and len(vis.points) >= 10:
            segs.append(vis.image_segment)
            pts.append(vis.points)
    return Frame(rgb, hits.depth.astype(np.float32), intr, nos_c, segs, pts,
                 camera.gravity_camera)
