"""Rendering a scene: exact ray-cast depth, textured and sun-lit colour, sensor effects, truth.

World frame W: x right, y forward, z up (metres), floor at z = 0; camera OpenCV optical. Shadows
are cast by shadow rays towards the sun against the same boxes. Deterministic for a given seed.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from stairloc.data.synth.raycast import (
    FLOOR_PLANE,
    NO_HIT,
    Box,
    all_boxes,
    camera_rays,
    cast,
    intersect,
)
from stairloc.data.synth.scene import Camera, D455_640x480, Light, Scene, SensorConfig
from stairloc.data.synth.sensor import colour_camera, depth_sensor
from stairloc.data.synth.staircase import StairSpec
from stairloc.data.synth.textures import MATERIALS, shade_albedo
from stairloc.data.synth.truth import frame_truth
from stairloc.inference.geometry.camera import Intrinsics

#: The simple camera of tests and the demo is the scene camera.
CameraSpec = Camera
__all__ = ["D455_640x480", "CameraSpec", "Frame", "render", "render_scene"]  # noqa: RUF022


@dataclass
class Frame:
    """One rendered frame and its truth (camera frame, metres)."""

    rgb: np.ndarray                    # (H, W, 3) uint8
    depth: np.ndarray                  # (H, W) float32 metres as the sensor gives it, 0 = hole
    depth_exact: np.ndarray            # (H, W) float32 exact z-depth, 0 = nothing
    intrinsics: Intrinsics
    camera: Camera
    truth: dict[str, Any]
    nosings_camera: np.ndarray         # (M, 2, 3) every nosing's end points, nearest first
    visible_segments: list[np.ndarray]  # image segments [u0, v0, u1, v1] of visible nosings
    visible_points: list[np.ndarray]   # their visible 3D samples (one per image pixel)
    part: np.ndarray                   # (H, W) object part per pixel (index into PARTS)

    @property
    def gravity_camera(self) -> np.ndarray:
        return self.camera.gravity_camera


PARTS = ("none", "floor", "stair", "wall", "railing", "distractor", "ceiling", "lower_floor")


def _sun_cull(points: np.ndarray, sun: np.ndarray):
    """Candidate points of a shadow test: those whose projection along the sun falls inside the
    box's projected bounding rectangle (and that lie on the far side of it from the sun)."""
    a = np.cross(sun, [0.0, 0.0, 1.0] if abs(sun[2]) < 0.9 else [1.0, 0.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(sun, a)
    pa, pb, ps = points @ a, points @ b, points @ sun

    def candidates(corners: np.ndarray) -> np.ndarray:
        ca, cb, cs = corners @ a, corners @ b, corners @ sun
        m = ((pa >= ca.min()) & (pa <= ca.max()) & (pb >= cb.min()) & (pb <= cb.max())
             & (ps <= cs.max()))
        return np.flatnonzero(m)

    return candidates


def surface_albedo(scene: Scene, hits) -> tuple[np.ndarray, np.ndarray]:
    """Per pixel of a cast: the hit surface's textured albedo (H*W, 3) and whether it is shiny
    (H*W,); zero where nothing was hit. The colour render and the IR views share it."""
    ids = hits.box_id.reshape(-1)
    pts = hits.point.reshape(-1, 3)
    nrm = hits.normal.reshape(-1, 3)
    boxes = all_boxes(list(scene.groups))
    # Surfaces as small integers (string arrays are slow to index and to unique).
    names_all = [b.surface for _, b in boxes] + [scene.floor_surface, "none"]
    kinds = sorted(set(names_all))
    code = np.array([kinds.index(n) for n in names_all], dtype=np.int16)
    sid = np.where(ids >= 0, ids, np.where(ids == FLOOR_PLANE, len(boxes), len(boxes) + 1))
    pix = code[sid]
    albedo = np.zeros((len(ids), 3))
    shiny = np.zeros(len(ids), dtype=bool)
    for k, name in enumerate(kinds):
        if name == "none":
            continue
        m = pix == k
        if not m.any():
            continue
        mat = MATERIALS[name]
        albedo[m] = shade_albedo(mat, pts[m], nrm[m], scene.seed * 31 + k, dirt=scene.dirt)
        shiny[m] = mat.shiny
    return albedo, shiny


def _shade(scene: Scene, hits, light: Light, dirs_w: np.ndarray) -> tuple[np.ndarray, ...]:
    """Linear radiance (H, W, 3), surface radiance (H, W), |cos view| (H, W), shiny (H, W)."""
    h, w = hits.depth.shape
    ids = hits.box_id.reshape(-1)
    pts = hits.point.reshape(-1, 3)
    nrm = hits.normal.reshape(-1, 3)
    albedo, shiny = surface_albedo(scene, hits)
    view = -dirs_w / np.linalg.norm(dirs_w, axis=1, keepdims=True)
    cos_view = np.abs(np.sum(view * nrm, axis=1))
    irradiance = np.full(len(ids), light.ambient)
    spec = np.zeros(len(ids))
    if light.sun_dir_w is not None:
        s = light.sun_dir_w
        lam = np.clip(nrm @ s, 0.0, 1.0)
        lit = np.flatnonzero((lam > 0) & (ids != NO_HIT))
        if len(lit):
            origin = pts[lit] + nrm[lit] * 1e-3
            t, _, _ = intersect(origin, np.broadcast_to(s, (len(lit), 3)), list(scene.groups),
                                _sun_cull(origin, s))
            sunlit = ~np.isfinite(t)
            irradiance[lit[sunlit]] += light.sun * lam[lit[sunlit]]
            half = (view[lit] + s) / np.linalg.norm(view[lit] + s, axis=1, keepdims=True)
            spec[lit[sunlit]] = (np.clip(np.sum(half * nrm[lit], axis=1), 0, 1)[sunlit] ** 40
                                 * shiny[lit[sunlit]])
    else:
        # No sun: lamps overhead, so horizontal faces (treads) are lit more than vertical ones
        # (risers), as indoors.
        key = np.array([0.15, -0.35, 0.92])
        irradiance += 0.6 * np.clip(nrm @ (key / np.linalg.norm(key)), 0.0, 1.0)
    # Sky light reaches less far into a stairwell: a crude ambient occlusion below floor level.
    irradiance *= np.clip(1.0 + 0.5 * np.minimum(pts[:, 2], 0.0), 0.45, 1.0)
    radiance = albedo * irradiance[:, None] + 0.6 * spec[:, None]
    sky = ids == NO_HIT
    if scene.kind == "outdoor":
        up = np.clip(dirs_w[:, 2] / np.linalg.norm(dirs_w, axis=1), 0, 1)
        radiance[sky] = (np.array([0.75, 0.82, 0.95])[None, :]
                         * (0.9 - 0.3 * up[sky, None]) * (light.ambient + 0.5))
    else:
        radiance[sky] = 0.05
    surf_rad = np.where(sky, 0.0, radiance.mean(axis=1) * light.exposure)
    return (radiance.reshape(h, w, 3), surf_rad.reshape(h, w), cos_view.reshape(h, w),
            shiny.reshape(h, w))


def render_scene(scene: Scene, clean: bool = False) -> Frame:
    """Render ``scene``. ``clean`` skips the sensor: exact depth, no blur, noise or vignetting."""
    cam = scene.camera
    intr = cam.intrinsics
    R = cam.world_R_camera
    hits = cast(intr.K, intr.width, intr.height, R, cam.position, list(scene.groups),
                floor_z=0.0 if scene.floor_plane else None)
    dirs_w = camera_rays(intr.K, intr.width, intr.height).reshape(-1, 3) @ R.T
    linear, surf_rad, cos_view, shiny = _shade(scene, hits, scene.light, dirs_w)
    rng = np.random.default_rng([scene.seed, 7])
    if clean:
        rgb = colour_camera(linear, scene.light.exposure, 0.0, 0.0, 0.0, rng)
        depth = hits.depth.astype(np.float32)
    else:
        rgb = colour_camera(linear, scene.light.exposure, scene.blur_sigma_px, scene.noise_sigma,
                            scene.vignetting, rng)
        if scene.sensor.model == "stereo":
            from stairloc.data.synth.stereo import stereo_depth

            depth = stereo_depth(scene)
        else:
            depth = depth_sensor(hits.depth, surf_rad, cos_view, shiny, intr.fx, scene.sensor,
                                 rng)

    boxes = all_boxes(list(scene.groups))
    parts = np.array([PARTS.index(b.part) for _, b in boxes] + [PARTS.index("floor"), 0])
    ids = hits.box_id
    part = parts[np.where(ids >= 0, ids, np.where(ids == FLOOR_PLANE, len(boxes), len(boxes) + 1))]
    truth, nos_c, segs, pts = frame_truth(scene, hits.depth, part == PARTS.index("stair"))
    truth["scene"] = scene.describe()
    return Frame(rgb, depth, hits.depth.astype(np.float32), intr, cam, truth, nos_c, segs, pts,
                 part.astype(np.uint8))


def render(stair: StairSpec, camera: Camera | None = None, seed: int = 0,
           sensor: SensorConfig | None = None, walls: bool = False,
           extra_boxes: tuple[Box, ...] = ()) -> Frame:
    """A frame of one staircase alone (``walls``: between its side walls; ``extra_boxes``:
    more boxes in the staircase frame, such as a post in front of it): clean (exact depth;
    for tests and the demo), or with ``sensor``'s depth (analytic noise or active stereo; the
    colour stays clean)."""
    stair = dataclasses.replace(stair, tread_surface="concrete", riser_surface="concrete",
                                floor_surface="tiles")
    camera = camera or Camera()
    light = Light(np.array([0.3, -0.5, 0.8]) / math.sqrt(0.98), 0.65, 0.35, 1.0)
    boxes = stair.boxes() + (stair.side_walls("plaster") if walls else []) + list(extra_boxes)
    scene = Scene(stair, (stair.frame_group(boxes),), stair.direction == "up", "tiles",
                  light, camera, sensor or SensorConfig(), 0.0, seed, 0.0, 0.0, 0.0, "outdoor")
    return render_scene(scene, clean=sensor is None)
