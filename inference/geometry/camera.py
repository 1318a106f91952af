"""Pinhole projection and unprojection, with optional OpenCV lens distortion.

Camera frame: OpenCV optical (x right, y down, z forward), metres. Pixels: (u, v) = (column,
row) with the centre of the top-left pixel at (0, 0). Depth is the z coordinate (what an aligned
RealSense/ROS depth image holds), not the range along the ray.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import cv2
import numpy as np

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics of an image of ``width`` x ``height`` pixels.

    ``dist`` are OpenCV distortion coefficients (k1, k2, p1, p2[, k3[, k4, k5, k6[, s1, s2, s3,
    s4[, tau_x, tau_y]]]]): 4, 5, 8, 12 or 14 of them; empty or all zero means an undistorted
    (rectified) image.
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    dist: tuple[float, ...] = field(default=())

    @property
    def K(self) -> np.ndarray:
        """The 3x3 camera matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def distorted(self) -> bool:
        return any(c != 0.0 for c in self.dist)


def normalized_rays(pixels: np.ndarray, intr: Intrinsics) -> np.ndarray:
    """Pixels (N, 2) -> normalised image coordinates (N, 2) = (x/z, y/z), undistorting if needed."""
    pixels = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
    if intr.distorted and len(pixels):
        und = cv2.undistortPoints(pixels.reshape(-1, 1, 2), intr.K, np.asarray(intr.dist))
        return und.reshape(-1, 2)
    return np.column_stack(((pixels[:, 0] - intr.cx) / intr.fx, (pixels[:, 1] - intr.cy) / intr.fy))


def unproject(pixels: np.ndarray, depth: np.ndarray, intr: Intrinsics) -> np.ndarray:
    """Pixels (N, 2) with z-depths (N,) in metres -> points (N, 3) in the camera frame, metres.

    The paper's P = d K^-1 [u, v, 1]^T, with lens distortion removed first when ``intr`` has it.
    """
    xy = normalized_rays(pixels, intr)
    d = np.asarray(depth, dtype=np.float64).reshape(-1)
    return np.column_stack((xy[:, 0] * d, xy[:, 1] * d, d))


def project(points: np.ndarray, intr: Intrinsics) -> np.ndarray:
    """Points (N, 3) in the camera frame (metres, z > 0) -> pixels (N, 2), distortion applied.

    The paper's p~ = K P / d. Points at or behind the camera plane give non-finite pixels.
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    in_front = pts[:, 2] > 0
    if intr.distorted and len(pts):
        # OpenCV's own model, every coefficient it takes (4, 5, 8, 12 or 14: thin prism and
        # tilt too), so that project is the inverse of unproject's cv2.undistortPoints.
        out = np.full((len(pts), 2), np.nan)
        if in_front.any():
            px, _ = cv2.projectPoints(pts[in_front].reshape(-1, 1, 3), np.zeros(3), np.zeros(3),
                                      intr.K, np.asarray(intr.dist, dtype=np.float64))
            out[in_front] = px.reshape(-1, 2)
        return out
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.where(in_front, pts[:, 2], np.nan)
        x, y = pts[:, 0] / z, pts[:, 1] / z
    return np.column_stack((intr.fx * x + intr.cx, intr.fy * y + intr.cy))


def realsense_intrinsics(fx: float, fy: float, ppx: float, ppy: float, width: int,
                         height: int, model: str, coeffs: list[float]) -> Intrinsics:
    """The :class:`Intrinsics` of a RealSense video stream (``rs.intrinsics`` fields, or a
    recording's camera info; ``model`` the name of its ``rs.distortion``, lower case with
    underscores). Brown-Conrady coefficients are OpenCV's (k1, k2, p1, p2,
    k3); the inverse and modified Brown-Conrady models of the colour streams are not, and their
    coefficients (zero on D4xx colour streams) are dropped with a warning when not zero."""
    dist: tuple[float, ...] = ()
    if any(abs(c) > 0 for c in coeffs):
        if model == "brown_conrady":
            dist = tuple(float(c) for c in coeffs[:5])
        else:
            log.warning("RealSense distortion model %s (%s) is not OpenCV's: ignored", model,
                        ", ".join(f"{c:.4g}" for c in coeffs))
    return Intrinsics(float(fx), float(fy), float(ppx), float(ppy), int(width), int(height), dist)
