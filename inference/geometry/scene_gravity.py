"""Gravity from the scene: the direction that makes the floor and treads level and the walls and
risers upright, from the depth image alone.

Why: without an IMU or extrinsics, camera +y is only a guess, and a camera pitched 27 degrees
gives every height and the rise wrong by that much (a real Kinect frame: rise 0.21 m instead of
0.09 m). Built environments are mostly horizontal and vertical planes, so their normals tell
which way is up.

How (camera frame, OpenCV optical: x right, y down, z forward; metres):
1. The depth image is cut into square patches (``patch_fraction`` of the image width); each
   patch with enough valid depth gets a least-squares plane, fitted in inverse depth (see
   :func:`patch_planes`), kept where the patch is flat (``max_residual``) and turned to face the
   camera.
2. Hypotheses for "up" are the patch normals within ``prior_cone_deg`` of camera -y (a floor
   seen by a camera above it faces up and towards it; a ceiling faces down and is never one).
   The distinct orientations of most horizontal support (patches whose normal is within
   ``inlier_deg`` of it) are refined (step 3) and scored by the patches each makes horizontal
   plus half of those it makes vertical (normal within ``inlier_deg`` of perpendicular), times a
   mild prior for small camera tilts: in a room of floor and walls both the floor's and a wall's
   normal make every patch an inlier, and the prior picks the floor.
3. The best is refined: up = the unit u maximising sum (n.u)^2 over horizontal inliers minus
   sum (n.u)^2 over vertical ones (the top eigenvector of their weighted scatter difference),
   with the inlier band narrowed twice.

Trust: ``std_deg`` is the 1-sigma angle, the horizontal inliers' RMS angle over the square root
of their count, combined with ``systematic_deg`` (real depth bends planes near edges and
corners by more than the per-patch noise says). An estimate with too few horizontal patches,
whose runner-up orientation (at least 20 degrees away) scores nearly as well, or that rests on
one steeply tilted plane with nothing upright beside it, gets no std (None): the caller must not
trust it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from stairloc.inference.common.dataclass_config import (
    NON_NEGATIVE,
    OPEN_FRACTION,
    POSITIVE,
    limits,
    up_to,
)
from stairloc.inference.geometry.camera import Intrinsics
from stairloc.inference.geometry.depth import valid_depth_mask

#: Hypotheses at least this far from the best count as a different answer (degrees).
_RIVAL_SEPARATION_DEG = 20.0
#: Depth is sampled down to at most this many columns (a patch is then 8 samples a side at the
#: default patch_fraction): the planes' normals need no more, and it keeps the estimate cheap.
_SAMPLED_WIDTH = 320
#: Patch normals tried as "up" (evenly spread over the image when there are more).
_MAX_HYPOTHESES = 64
#: Vertical support counts half: the band of normals perpendicular to a hypothesis covers far
#: more of the sphere than the cap around it, so it also collects noisy normals of any plane.
_VERTICAL_WEIGHT = 0.5


@dataclass(frozen=True)
class SceneGravityConfig:
    """Settings of the scene gravity estimate (section ``gravity`` of the pipeline config)."""

    _limits = POSITIVE   # numeric fields without limits of their own

    #: Estimate gravity from the scene when none is given (else camera +y is assumed).
    from_scene: bool = True
    #: Side of a patch as a fraction of the image width (16 px at 640).
    patch_fraction: float = field(default=0.025, metadata=limits(up_to(0.5)))
    #: Share of a patch's pixels that need a depth.
    min_fill: float = field(default=0.6, metadata=limits(OPEN_FRACTION))
    #: A patch is flat when the RMS residual of its plane fit is within this fraction of its
    #: depth (inverse depth, relative).
    max_residual: float = 0.02
    #: "Up" lies within this angle of camera -y (degrees; 90 would admit any tilt).
    prior_cone_deg: float = field(default=85.0, metadata=limits(up_to(90)))
    #: A patch is horizontal (vertical) within this angle (degrees).
    inlier_deg: float = field(default=8.0, metadata=limits(up_to(45)))
    #: Fewer horizontal patches than this: no trusted estimate.
    min_horizontal_patches: int = 10
    #: With fewer vertical patches than this (one plane alone), the estimate is trusted only
    #: within ``lone_plane_max_tilt_deg`` of camera +y.
    min_vertical_patches: int = field(default=5, metadata=limits(NON_NEGATIVE))
    lone_plane_max_tilt_deg: float = field(default=30.0, metadata=limits(up_to(90)))
    #: A runner-up hypothesis scoring above this share of the best: no trusted estimate.
    max_rival_ratio: float = field(default=0.8, metadata=limits(OPEN_FRACTION))
    #: Angle error (degrees, 1 sigma) added to the statistical one: planes bent by the sensor.
    systematic_deg: float = field(default=1.0, metadata=limits(NON_NEGATIVE))
    #: An estimate with a larger std (degrees) is not trusted (camera +y is assumed instead).
    max_std_deg: float = 3.0
    #: A given gravity (flag, IMU, extrinsics) farther than this from a trusted scene estimate
    #: (degrees) is kept, with a warning ...
    disagree_warn_deg: float = 20.0
    #: ... where the scene is looked at for a given gravity too (costs the estimate's time).
    check_given: bool = True


@dataclass(frozen=True)
class SceneGravity:
    """The estimate: unit gravity (down) in the camera frame, its 1-sigma angle in degrees (None:
    not to be trusted) and the patches behind it."""

    gravity: np.ndarray
    std_deg: float | None
    horizontal_patches: int
    vertical_patches: int

    def trusted(self, max_std_deg: float) -> bool:
        return self.std_deg is not None and self.std_deg <= max_std_deg


def patch_planes(depth: np.ndarray, intr: Intrinsics, patch_px: int, min_fill: float,
                 max_residual: float, min_range_m: float, max_range_m: float, step: int = 1
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Unit normals (N, 3), facing the camera (camera frame, OpenCV optical), and weights (N,:
    the points) of the flat patches of ``patch_px`` samples a side, the depth sampled every
    ``step``-th pixel.

    A plane n.X = d seen through a pinhole has an inverse depth linear in the pixel:
    1/z = A u + B v + C with n proportional to (A fx, B fy, C + A cx + B cy). The fit is linear
    least squares of 1/z on (u, v): depth noise acts along the rays, which a 3D total-least-
    squares fit would turn into a tilt of foreshortened planes (1.5 deg on a floor seen from a
    level camera), while here it is noise of the fitted value only. A patch is flat where the
    RMS residual of 1/z is within ``max_residual`` of its mean (a fraction: 0.02 = 2% of the
    depth). Lens distortion bends a plane by far less than the patch-to-patch noise and is not
    removed.
    """
    sums = patch_sums(depth, patch_px, min_range_m, max_range_m, step)
    if len(sums) == 0:
        return np.zeros((0, 3)), np.zeros(0)
    w = depth[::step, ::step].shape[1] // patch_px
    h = len(sums) // w
    side = patch_px * step
    u0 = np.tile(np.arange(w) * side, h).astype(np.float64)
    v0 = np.repeat(np.arange(h) * side, w).astype(np.float64)
    count = sums[:, 0]
    full = count >= min_fill * patch_px * patch_px
    if not full.any():
        return np.zeros((0, 3)), np.zeros(0)
    coef, flat, n_pts, _ = inverse_depth_planes(sums[full], max_residual)
    A, B = coef[:, 0], coef[:, 1]
    C = coef[:, 2] - A * u0[full] - B * v0[full]
    normals = np.column_stack((A * intr.fx, B * intr.fy, C + A * intr.cx + B * intr.cy))
    norm = np.linalg.norm(normals, axis=1)
    flat &= norm > 0
    normals = normals[flat] / norm[flat, None]
    # n.X = d with d = 1/|coef scaled| > 0 for this orientation: X on the plane has n.X > 0, so
    # turn every normal to face the camera (n.X < 0).
    return -normals, n_pts[flat]


def patch_sums(depth: np.ndarray, patch_px: int, min_range_m: float, max_range_m: float,
               step: int = 1) -> np.ndarray:
    """Per patch of ``patch_px`` samples a side (the depth, metres, sampled every ``step``-th
    pixel; row-major, whole patches only), the sums (n, u, v, uu, uv, vv, uw, vw, w, ww) over
    its valid pixels, w = 1/z and (u, v) pixels from the patch's corner: (patches, 10)."""
    sampled = depth[::step, ::step]
    h, w = sampled.shape[0] // patch_px, sampled.shape[1] // patch_px
    if h == 0 or w == 0:
        return np.zeros((0, 10))
    z = np.asarray(sampled[:h * patch_px, :w * patch_px], dtype=np.float64)
    valid = valid_depth_mask(z, min_range_m, max_range_m)
    inv = np.divide(1.0, z, out=np.zeros_like(z), where=valid)
    # Pixel coordinates within each patch (a well-conditioned fit); the patches' origins apart.
    local = np.arange(patch_px, dtype=np.float64) * step
    one = valid.astype(np.float64)
    u = one * np.tile(local, w)[None, :]
    v = one * np.tile(local, h)[:, None]
    # Per-patch sums by OpenCV's area resize (at an integer ratio, each block's mean): several
    # times faster than numpy's reshape-and-sum.
    return np.column_stack([
        cv2.resize(np.multiply(a, b), (w, h), interpolation=cv2.INTER_AREA).reshape(-1)
        for a, b in ((one, one), (u, one), (v, one), (u, u), (u, v), (v, v), (u, inv),
                     (v, inv), (inv, one), (inv, inv))]) * float(patch_px * patch_px)


def inverse_depth_planes(sums: np.ndarray, max_residual: float
                          ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per patch, from its sums (:func:`patch_sums`) with w = 1/z: the least-squares (A, B, C)
    of 1/z = A u + B v + C (normal equations in closed form), whether the patch is flat (RMS
    residual within ``max_residual`` of its mean inverse depth), its count of points and its
    residual sum of squares (1/m^2)."""
    n1, su, sv, suu, suv, svv, suw, svw, sw, sww = sums.T
    rhs = np.column_stack((suw, svw, sw))
    adj = np.stack((svv * n1 - sv * sv, sv * su - suv * n1, suv * sv - svv * su,
                    suu * n1 - su * su, suv * su - suu * sv, suu * svv - suv * suv), axis=1)
    det = suu * adj[:, 0] + suv * adj[:, 1] + su * adj[:, 2]
    solvable = det > 1e-6 * suu * svv * n1
    safe = np.where(solvable, det, 1.0)
    coef = np.column_stack((adj[:, 0] * suw + adj[:, 1] * svw + adj[:, 2] * sw,
                            adj[:, 1] * suw + adj[:, 3] * svw + adj[:, 4] * sw,
                            adj[:, 2] * suw + adj[:, 4] * svw + adj[:, 5] * sw)) / safe[:, None]
    # RMS residual from the sums: sum r^2 = sum w^2 - coef . rhs (least squares identity).
    sq = sww - np.sum(coef * rhs, axis=1)
    flat = solvable & (np.sqrt(np.maximum(sq, 0.0) / n1) <= max_residual * (sw / n1))
    return coef, flat, n1, np.where(solvable, np.maximum(sq, 0.0), np.inf)


def _support(hypotheses: np.ndarray, normals: np.ndarray, weights: np.ndarray,
             inlier_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """Weight of the patches each hypothesis makes horizontal, and vertical."""
    dots = hypotheses @ normals.T
    horizontal = (dots > np.cos(np.radians(inlier_deg))).astype(np.float64) @ weights
    vertical = (np.abs(dots) < np.sin(np.radians(inlier_deg))).astype(np.float64) @ weights
    return horizontal, vertical


def _modes(hypotheses: np.ndarray, horizontal: np.ndarray, separation_deg: float,
           max_modes: int = 5, min_share: float = 0.01) -> np.ndarray:
    """Indices of the distinct planes' orientations: the hypotheses of most horizontal support,
    each at least ``separation_deg`` from those taken before, down to ``min_share`` of the best.
    (Scoring every hypothesis by vertical support too would favour any direction lying in a
    large plane: all of the floor is vertical to it.)"""
    remaining = horizontal.astype(np.float64)
    floor = min_share * float(remaining.max())
    cos_sep = np.cos(np.radians(separation_deg))
    taken: list[int] = []
    while len(taken) < max_modes:
        i = int(np.argmax(remaining))
        if remaining[i] < floor or remaining[i] < 0:
            break
        taken.append(i)
        remaining[hypotheses @ hypotheses[i] >= cos_sep] = -1.0  # suppress its neighbours
    return np.asarray(taken, dtype=int)


def _refine(up: np.ndarray, normals: np.ndarray, weights: np.ndarray, inlier_deg: float
            ) -> tuple[np.ndarray, np.ndarray]:
    """Up re-fitted to its horizontal and vertical inliers (bands inlier_deg, then narrower);
    (up, horizontal inlier mask)."""
    for tol in (inlier_deg, 0.6 * inlier_deg, 0.5 * inlier_deg):
        dots = normals @ up
        horiz = dots > np.cos(np.radians(tol))
        vert = np.abs(dots) < np.sin(np.radians(tol))
        if not horiz.any():
            break
        scatter = ((normals[horiz] * weights[horiz, None]).T @ normals[horiz]
                   - (normals[vert] * weights[vert, None]).T @ normals[vert])
        top = np.linalg.eigh(scatter)[1][:, -1]
        up = top if top @ up > 0 else -top
    dots = normals @ up
    return up, dots > np.cos(np.radians(0.5 * inlier_deg))


def estimate_scene_gravity(depth: np.ndarray, intr: Intrinsics, cfg: SceneGravityConfig,
                           min_range_m: float = 0.1, max_range_m: float = 10.0
                           ) -> SceneGravity | None:
    """Gravity (down, unit, camera frame) from the depth image's planes; None where no patch is
    flat or none faces up within the prior cone. See the module docstring."""
    step = max(1, -(-depth.shape[1] // _SAMPLED_WIDTH))  # ceil: at most _SAMPLED_WIDTH columns
    patch = max(4, round(cfg.patch_fraction * depth.shape[1] / step))
    normals, weights = patch_planes(depth, intr, patch, cfg.min_fill, cfg.max_residual,
                                    min_range_m, max_range_m, step)
    candidates = normals[-normals[:, 1] > np.cos(np.radians(cfg.prior_cone_deg))]
    if len(candidates) == 0:
        return None
    if len(candidates) > _MAX_HYPOTHESES:  # enough: a plane has many patches
        pick = np.arange(_MAX_HYPOTHESES) * (len(candidates) / _MAX_HYPOTHESES)
        candidates = candidates[pick.astype(int)]
    horizontal, _ = _support(candidates, normals, weights, cfg.inlier_deg)
    modes = _modes(candidates, horizontal, _RIVAL_SEPARATION_DEG)
    refined = np.array([_refine(candidates[m], normals, weights, cfg.inlier_deg)[0]
                        for m in modes])
    horizontal, vertical = _support(refined, normals, weights, cfg.inlier_deg)
    # In a room of floor and walls the floor's and a wall's orientation both make every patch
    # horizontal or vertical; the prior for small camera tilts (1 at camera -y, 0.56 at 60
    # degrees, 0.25 at 90) picks the floor.
    scores = (horizontal + _VERTICAL_WEIGHT * vertical) * (0.5 - 0.5 * refined[:, 1]) ** 2
    ranked = np.argsort(-scores, kind="stable")
    rival = float(scores[ranked[1]] / scores[ranked[0]]) if len(modes) > 1 else 0.0
    up, horiz = _refine(refined[ranked[0]], normals, weights, cfg.inlier_deg)
    vert = np.abs(normals @ up) < np.sin(np.radians(0.5 * cfg.inlier_deg))
    n_h, n_v = int(horiz.sum()), int(vert.sum())
    # One plane alone (no upright surface beside it) is taken for the floor only at a moderate
    # tilt: a camera pitched up at a wall sees a plane just like that.
    lone_plane = n_v < cfg.min_vertical_patches and -up[1] < np.cos(
        np.radians(cfg.lone_plane_max_tilt_deg))
    std = None
    if n_h >= cfg.min_horizontal_patches and rival <= cfg.max_rival_ratio and not lone_plane:
        residual = np.degrees(np.arccos(np.clip(normals[horiz] @ up, -1.0, 1.0)))
        statistical = float(np.sqrt(np.mean(residual ** 2) / n_h))
        std = float(np.hypot(statistical, cfg.systematic_deg))
    return SceneGravity(-up, std, n_h, n_v)
