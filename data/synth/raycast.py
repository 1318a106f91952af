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
    """An axis-aligned box [lo, hi] in its group's frame (metres), with a surface material
    name (:data:`~stairloc.data.synth.textures.MATERIALS`) and the scene part it belongs to."""

    lo: tuple[float, float, float]
    hi: tuple[float, float, float]
    surface: str = "concrete"
    part: str = "stair"


@dataclass(frozen=True)
class BoxGroup:
    """Boxes sharing one frame: W = R @ local + origin."""

    R: np.ndarray
    origin: np.ndarray
    boxes: tuple[Box, ...]


@dataclass
class RayHits:
    """Per-pixel result of a cast: z-depth (0 = no hit), surface normal in W, and what was hit:
    the index of the box in the flattened list of all groups' boxes, FLOOR_PLANE, or NO_HIT."""

    depth: np.ndarray      # (H, W) float64, metres
    normal: np.ndarray     # (H, W, 3) unit normals in W (zeros where no hit)
    box_id: np.ndarray     # (H, W) int32
    point: np.ndarray      # (H, W, 3) hit points in W


NO_HIT, FLOOR_PLANE = -1, -2


def all_boxes(groups: list[BoxGroup]) -> list[tuple[BoxGroup, Box]]:
    """Every (group, box) in the order of the ids that :func:`cast` reports."""
    return [(g, b) for g in groups for b in g.boxes]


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


def box_corners(grp: BoxGroup, box: Box) -> np.ndarray:
    """The 8 corners (8, 3) of a box in W."""
    lo, hi = np.asarray(box.lo), np.asarray(box.hi)
    c = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                  for z in (lo[2], hi[2])])
    return c @ grp.R.T + grp.origin


def intersect(origins: np.ndarray, dirs: np.ndarray, groups: list[BoxGroup],
              candidates, t_best: np.ndarray | None = None
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """First hit of rays origins + t * dirs (t > 0) with the boxes.

    ``candidates(corners)`` returns the indices of the rays that may hit a box with those W
    corners (a conservative cull, or all rays). ``t_best`` (N,) caps t (pass the floor's).
    Returns (t (inf where no hit), normal in W (N, 3), box id (N,), NO_HIT where no hit).
    """
    n = len(dirs)
    origins = np.asarray(origins, dtype=np.float64)
    one_origin = origins.ndim == 1           # a camera's rays: one origin for all of them
    o_all = np.broadcast_to(origins, (n, 3))
    t_best = np.full(n, np.inf) if t_best is None else t_best.copy()
    normal = np.zeros((n, 3))
    box_id = np.full(n, NO_HIT, dtype=np.int32)
    for bid, (grp, box) in enumerate(all_boxes(groups)):
        idx = candidates(box_corners(grp, box))
        if len(idx) == 0:
            continue
        d_l = (dirs[idx] @ grp.R).astype(np.float32)
        if one_origin:                       # the same row for every ray: computed once
            o_l = ((origins - grp.origin) @ grp.R).astype(np.float32)
        else:
            o_l = ((o_all[idx] - grp.origin) @ grp.R).astype(np.float32)
        lo, hi = np.asarray(box.lo, np.float32), np.asarray(box.hi, np.float32)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / d_l
            t1, t2 = (lo - o_l) * inv, (hi - o_l) * inv
        tn, tf = np.fmin(t1, t2), np.fmax(t1, t2)
        tn = np.where(np.isnan(tn), -np.inf, tn)
        tf = np.where(np.isnan(tf), np.inf, tf)
        # Over the three slabs, column by column (a reduction along an axis of length 3 costs
        # several times more): the entry axis is the first largest, as argmax gives it.
        t0, t1_, t2_ = tn[:, 0], tn[:, 1], tn[:, 2]
        axis = np.where((t0 >= t1_) & (t0 >= t2_), 0, np.where(t1_ >= t2_, 1, 2))
        t_enter = np.maximum(np.maximum(t0, t1_), t2_).astype(np.float64)
        t_exit = np.minimum(np.minimum(tf[:, 0], tf[:, 1]), tf[:, 2])
        hit = (t_exit >= t_enter) & (t_enter > 1e-6) & (t_enter < t_best[idx])
        if not hit.any():
            continue
        k = np.flatnonzero(hit)
        rows = idx[k]
        t_best[rows] = t_enter[k]
        n_local = np.zeros((len(k), 3))
        n_local[np.arange(len(k)), axis[k]] = -np.sign(d_l[k, axis[k]])
        normal[rows] = n_local @ grp.R.T
        box_id[rows] = bid
    return t_best, normal, box_id


_EDGES = [(i, j) for i in range(8) for j in range(i + 1, 8) if bin(i ^ j).count("1") == 1]


def _pixel_cull(K: np.ndarray, width: int, height: int, world_R_camera: np.ndarray,
                position: np.ndarray, near: float = 1e-3):
    """Candidate pixels of a box: the image rectangle spanned by the part of the box in front
    of the camera (its corners there, and where its edges cross the near plane)."""

    def candidates(corners: np.ndarray) -> np.ndarray:
        c = (corners - position) @ world_R_camera
        front = c[:, 2] > near
        if not front.any():
            return np.zeros(0, dtype=np.int64)
        pts = [c[front]]
        for i, j in _EDGES:
            if front[i] != front[j]:
                t = (near - c[i, 2]) / (c[j, 2] - c[i, 2])
                pts.append((c[i] + t * (c[j] - c[i]))[None, :])
        p = np.concatenate(pts)
        u = K[0, 0] * p[:, 0] / p[:, 2] + K[0, 2]
        v = K[1, 1] * p[:, 1] / p[:, 2] + K[1, 2]
        u0, u1 = max(int(np.floor(u.min())) - 1, 0), min(int(np.ceil(u.max())) + 1, width - 1)
        v0, v1 = max(int(np.floor(v.min())) - 1, 0), min(int(np.ceil(v.max())) + 1, height - 1)
        if u0 > u1 or v0 > v1:
            return np.zeros(0, dtype=np.int64)
        rows, cols = np.mgrid[v0:v1 + 1, u0:u1 + 1]
        return (rows * width + cols).reshape(-1)

    return candidates


def cast(K: np.ndarray, width: int, height: int, world_R_camera: np.ndarray,
         camera_position: np.ndarray, groups: list[BoxGroup], floor_z: float | None = None
         ) -> RayHits:
    """Cast one ray per pixel against the boxes (and the plane z = floor_z when given)."""
    rays_c = camera_rays(K, width, height).reshape(-1, 3)
    dirs = rays_c @ np.asarray(world_R_camera).T               # W, with camera z component 1
    o = np.asarray(camera_position, dtype=np.float64)
    t_floor = np.full(len(dirs), np.inf)
    if floor_z is not None:
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (floor_z - o[2]) / dirs[:, 2]
        t_floor = np.where(np.isfinite(t) & (t > 1e-9), t, np.inf)
    t_best, normal, box_id = intersect(
        o, dirs, groups, _pixel_cull(K, width, height, np.asarray(world_R_camera), o), t_floor)
    on_floor = np.isfinite(t_floor) & (t_best == t_floor) & (box_id == NO_HIT)
    normal[on_floor] = (0.0, 0.0, 1.0) if floor_z is None or o[2] > floor_z else (0.0, 0.0, -1.0)
    box_id[on_floor] = FLOOR_PLANE

    hit_any = np.isfinite(t_best)
    depth = np.where(hit_any, t_best, 0.0)                       # rays have camera z = 1
    point = o + dirs * np.where(hit_any, t_best, 0.0)[:, None]
    shape = (height, width)
    return RayHits(depth.reshape(shape), normal.reshape(shape + (3,)), box_id.reshape(shape),
                   point.reshape(shape + (3,)))
