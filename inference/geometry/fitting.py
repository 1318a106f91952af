"""Total-least-squares lines and statistics of axial angles (theta and theta + pi are one line).

Works in any dimension; the points' frame and units are the caller's (camera or ground frame,
metres). Angles in radians.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class LineFit:
    """A total-least-squares line through points (N, d).

    ``direction`` is a unit vector; ``extent`` the (min, max) position of the points along it,
    measured from ``centroid``; ``rms`` the root-mean-square perpendicular residual.
    """

    centroid: np.ndarray
    direction: np.ndarray
    extent: tuple[float, float]
    rms: float
    n: int

    @property
    def length(self) -> float:
        return self.extent[1] - self.extent[0]

    @property
    def midpoint(self) -> np.ndarray:
        """Middle of the points' extent along the line."""
        return self.centroid + 0.5 * (self.extent[0] + self.extent[1]) * self.direction

    def residuals(self, points: np.ndarray) -> np.ndarray:
        """Perpendicular residual vectors (N, d) of ``points`` from the line."""
        rel = np.asarray(points, dtype=np.float64) - self.centroid
        return rel - np.outer(rel @ self.direction, self.direction)

    def angle_standard_error(self) -> float:
        """1-sigma error (radians) of the direction: residual std over the spread along the line."""
        if self.n < 3 or self.length <= 0:
            return float("inf")
        # Points are spread roughly uniformly along the extent: sum (t - mean)^2 = n L^2 / 12.
        spread = self.n * self.length**2 / 12.0
        dof = max(self.n - 2, 1)
        sigma2 = self.rms**2 * self.n / dof
        return float(np.sqrt(sigma2 / spread))


def fit_line(points: np.ndarray) -> LineFit:
    """TLS line through points (N, d), N >= 2: the principal axis of their covariance."""
    pts = np.asarray(points, dtype=np.float64)
    c = pts.mean(axis=0)
    rel = pts - c
    _, _, vt = np.linalg.svd(rel, full_matrices=False)
    d = vt[0]
    t = rel @ d
    perp = rel - np.outer(t, d)
    rms = float(np.sqrt(np.mean(np.sum(perp**2, axis=1))))
    return LineFit(c, d, (float(t.min()), float(t.max())), rms, len(pts))


def fit_line_robust(points: np.ndarray, threshold: float, rounds: int = 3,
                    hypotheses: int = 64, seed: int = 0) -> tuple[LineFit, np.ndarray]:
    """TLS line through the largest consensus of points (N, d): RANSAC, then refits.

    A hypothesis is the line through two points; its inliers lie within ``threshold`` (same
    units). The best consensus is refitted by TLS and its inliers recomputed ``rounds`` times.
    Returns the final fit and the inlier mask.
    """
    pts = np.asarray(points, dtype=np.float64)
    n = len(pts)
    if n < 3:
        return fit_line(pts), np.ones(n, dtype=bool)
    rng = np.random.default_rng(seed)
    i = rng.integers(0, n, hypotheses)
    j = (i + rng.integers(1, n, hypotheses)) % n             # j != i
    a, d = pts[i], pts[j] - pts[i]
    norm = np.linalg.norm(d, axis=1)
    ok = norm > 1e-9
    a, d = a[ok], d[ok] / norm[ok, None]
    rel = pts[None, :, :] - a[:, None, :]                     # (H, N, d)
    along = np.einsum("hnd,hd->hn", rel, d)
    dist2 = np.sum(rel**2, axis=2) - along**2
    support = (dist2 <= threshold**2).sum(axis=1)
    keep = dist2[int(np.argmax(support))] <= threshold**2 if len(support) else np.ones(n, bool)
    if keep.sum() < 2:
        keep = np.ones(n, dtype=bool)
    fit = fit_line(pts[keep])
    for _ in range(rounds):
        new = np.linalg.norm(fit.residuals(pts), axis=1) <= threshold
        if new.sum() < 2 or np.array_equal(new, keep):
            break
        keep = new
        fit = fit_line(pts[keep])
    return fit, keep


def axial_mean(angles: np.ndarray, weights: np.ndarray | None = None) -> tuple[float, float]:
    """Circular mean of axial angles (radians) and its mean resultant length R in [0, 1].

    Doubling the angles makes theta and theta + pi coincide; the mean of the doubled unit
    vectors, halved, is the mean line direction, in (-pi/2, pi/2].
    """
    a = np.asarray(angles, dtype=np.float64)
    w = np.ones_like(a) if weights is None else np.asarray(weights, dtype=np.float64)
    m = np.sum(w * np.exp(2j * a)) / max(float(np.sum(w)), 1e-300)
    mean = 0.5 * float(np.angle(m))
    return wrap_axial(mean), float(abs(m))


def wrap_axial(angle: float | np.ndarray) -> float | np.ndarray:
    """Wrap an axial angle (radians) into (-pi/2, pi/2]."""
    w = np.pi / 2 - np.mod(np.pi / 2 - np.asarray(angle, dtype=np.float64), np.pi)
    return float(w) if np.ndim(w) == 0 else w


def ransac_axial(angles: np.ndarray, weights: np.ndarray, tolerance_rad: float | np.ndarray
                 ) -> np.ndarray:
    """Inlier mask of the largest-weight set of axial angles within a tolerance of one another.

    ``tolerance_rad`` may be one value or one per angle (a short line's angle is less certain).
    Every angle is tried as the hypothesis (there are few lines per frame), then the consensus is
    refitted with its weighted axial mean.
    """
    a = np.asarray(angles, dtype=np.float64)
    w = np.asarray(weights, dtype=np.float64)
    if len(a) == 0:
        return np.zeros(0, dtype=bool)
    tol = np.broadcast_to(np.asarray(tolerance_rad, dtype=np.float64), a.shape)
    diff = np.abs(wrap_axial(a[:, None] - a[None, :]))
    support = (diff <= tol[None, :]) @ w
    best = diff[int(np.argmax(support))] <= tol
    mean, _ = axial_mean(a[best], w[best])
    refit = np.abs(wrap_axial(a - mean)) <= tol
    return refit if w[refit].sum() >= w[best].sum() else best
