"""Exact z-depth of a scene of boxes and a floor plane by vectorised ray casting (numpy only).

World frame W: x right, y forward, z up, metres; the floor the camera stands on is z = 0.
Boxes are axis-aligned in their own frame, which is W rotated by a yaw about z and shifted.
The camera is OpenCV optical (x right, y down, z forward); ``world_R_camera`` has the camera axes
as its columns in W. Depth is the camera z of the first surface hit; 0 where nothing is hit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Box:
    """An axis-aligned box [lo, hi] in a frame ``world_R_frame`` / ``origin`` (metres)."""

    lo: tuple[float, float, float]
    hi: tuple[float, float, float]
    material: int = 0


@dataclass(frozen=True)
class BoxGroup:
    """Boxes sharing one frame: W = R @ local + origin."""

    R: np.ndarray
    origin: np.ndarray
    boxes: tuple[Box, ...]


@dataclass
class RayHits:
    """Per-pixel result of a cast: z-depth (0 = no hit), surface normal in W, material id."""

    depth: np.ndarray      # (H, W) float64, metres
    normal: np.ndarray     # (H, W, 3) unit normals in W (zeros where no hit)
    material: np.ndarray   # (H, W) int32, -1 where no hit
    point: np.ndarray      # (H, W, 3) hit points in W


def level_camera_rotation(yaw_rad: float = 0.0, pitch_down_rad: float = 0.0,
                          roll_rad: float = 0.0) -> np.ndarray:
    """world_R_camera for a camera looking along W +y, then yawed (left positive), pitched down
    and rolled (clockwise in the image positive)."""
    base = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])  # columns: x_c y_c z_c
    cp, sp = np.cos(pitch_down_rad), np.sin(pitch_down_rad)
    pitch = np.array([[1, 0, 0], [0, cp, sp], [0, -sp, cp]])   # about camera x: z tilts down
    cr, sr = np.cos(roll_rad), np.sin(roll_rad)
    roll = np.array([[cr, -sr, 0], [sr, cr, 0], [0, 0, 1]])     # about camera z
    cy, sy = np.cos(yaw_rad), np.sin(yaw_rad)
    yaw = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])      # about world z
    return yaw @ base @ pitch @ roll


def camera_rays(K: np.ndarray, width: int, height: int) -> np.ndarray:
    """(H, W, 3) rays K^-1 [u, v, 1] in the camera frame (z = 1), pixel centres at integers."""
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    return np.stack(((u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)), axis=-1)


def cast(K: np.ndarray, width: int, height: int, world_R_camera: np.ndarray,
         camera_position: np.ndarray, groups: list[BoxGroup], floor_z: float | None = None,
         floor_material: int = 0) -> RayHits:
    """Cast one ray per pixel against the boxes (and the plane z = floor_z when given)."""
    rays_c = camera_rays(K, width, height).reshape(-1, 3)
    dirs = rays_c @ np.asarray(world_R_camera).T               # W, with camera z component 1
    o = np.asarray(camera_position, dtype=np.float64)
    n_px = len(dirs)
    t_best = np.full(n_px, np.inf)
    normal = np.zeros((n_px, 3))
    material = np.full(n_px, -1, dtype=np.int32)

    if floor_z is not None:
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (floor_z - o[2]) / dirs[:, 2]
        hit = np.isfinite(t) & (t > 1e-9)
        t_best[hit] = t[hit]
        normal[hit] = (0.0, 0.0, 1.0) if o[2] > floor_z else (0.0, 0.0, -1.0)
        material[hit] = floor_material

    for grp in groups:
        d_l = dirs @ grp.R                                       # into the group's frame
        o_l = (o - grp.origin) @ grp.R
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / d_l
        for box in grp.boxes:
            lo, hi = np.asarray(box.lo), np.asarray(box.hi)
            with np.errstate(invalid="ignore"):
                t1, t2 = (lo - o_l) * inv, (hi - o_l) * inv
            tn, tf = np.minimum(t1, t2), np.maximum(t1, t2)
            tn = np.where(np.isnan(tn), -np.inf, tn)
            tf = np.where(np.isnan(tf), np.inf, tf)
            t_enter, axis = tn.max(axis=1), tn.argmax(axis=1)
            t_exit = tf.min(axis=1)
            hit = (t_exit >= t_enter) & (t_enter > 1e-9) & (t_enter < t_best)
            if not hit.any():
                continue
            idx = np.flatnonzero(hit)
            t_best[idx] = t_enter[idx]
            n_local = np.zeros((len(idx), 3))
            n_local[np.arange(len(idx)), axis[idx]] = -np.sign(d_l[idx, axis[idx]])
            normal[idx] = n_local @ grp.R.T
            material[idx] = box.material

    hit_any = np.isfinite(t_best)
    depth = np.where(hit_any, t_best, 0.0)                       # rays have camera z = 1
    point = o + dirs * np.where(hit_any, t_best, 0.0)[:, None]
    shape = (height, width)
    return RayHits(depth.reshape(shape), normal.reshape(shape + (3,)), material.reshape(shape),
                   point.reshape(shape + (3,)))
