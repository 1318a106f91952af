"""Total-least-squares lines and statistics of axial angles (theta and theta + pi are one line).

Works in any dimension; the points' frame and units are the caller's (camera or ground frame,
metres). Angles in radians.
"""

from __future__ import annotations

from collections.abc import Sequence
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


class _Ragged:
    """Point sets of different sizes stacked into one (T, d) array, for batched fits."""

    def __init__(self, point_sets: Sequence[np.ndarray]) -> None:
        sets = [np.asarray(p, dtype=np.float64) for p in point_sets]
        self.counts = np.array([len(p) for p in sets], dtype=np.int64)
        if (self.counts < 1).any():
            raise ValueError("every point set needs at least one point")
        self.starts = np.concatenate(([0], np.cumsum(self.counts)[:-1]))
        self.points = np.concatenate(sets) if len(sets) > 1 else sets[0]
        self.owner = np.repeat(np.arange(len(sets)), self.counts)

    def sums(self, x: np.ndarray) -> np.ndarray:
        """Per-set sums of per-point values ``x`` (T, ...)."""
        return np.add.reduceat(x, self.starts, axis=0)


def _tls(r: _Ragged, keep: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centroid and principal direction (S, d) of each set's points where ``keep`` (T,)."""
    k = keep.astype(np.float64)
    count = np.maximum(r.sums(k), 1.0)
    centroid = r.sums(r.points * k[:, None]) / count[:, None]
    rel = (r.points - centroid[r.owner]) * k[:, None]
    # The d x d scatter matrix's top eigenvector is the SVD's first right singular vector, at a
    # fraction of the cost.
    _, vecs = np.linalg.eigh(r.sums(rel[:, :, None] * rel[:, None, :]))
    return centroid, vecs[:, :, -1]


def _fits(r: _Ragged, keep: np.ndarray, centroid: np.ndarray, direction: np.ndarray
          ) -> list[LineFit]:
    rel = r.points - centroid[r.owner]
    t = np.einsum("td,td->t", rel, direction[r.owner])
    perp = rel - t[:, None] * direction[r.owner]
    k = keep.astype(np.float64)
    count = r.sums(k)
    rms = np.sqrt(r.sums(np.einsum("td,td->t", perp, perp) * k) / np.maximum(count, 1.0))
    lo = np.minimum.reduceat(np.where(keep, t, np.inf), r.starts)
    hi = np.maximum.reduceat(np.where(keep, t, -np.inf), r.starts)
    return [LineFit(centroid[i], direction[i], (float(lo[i]), float(hi[i])), float(rms[i]),
                    int(count[i])) for i in range(len(r.counts))]


def fit_lines(point_sets: Sequence[np.ndarray]) -> list[LineFit]:
    """TLS line through each point set (N_i, d), N_i >= 1, all sets in one batched pass."""
    r = _Ragged(point_sets)
    keep = np.ones(len(r.points), dtype=bool)
    return _fits(r, keep, *_tls(r, keep))


def fit_line(points: np.ndarray) -> LineFit:
    """TLS line through points (N, d), N >= 2: the principal axis of their covariance."""
    return fit_lines([points])[0]


def fit_lines_robust(point_sets: Sequence[np.ndarray], thresholds: Sequence[float] | np.ndarray,
                     rounds: int = 3, hypotheses: int = 64, seed: int = 0
                     ) -> list[tuple[LineFit, np.ndarray]]:
    """:func:`fit_line_robust` for many point sets at once (one threshold each, same units as
    the points): the hypotheses of every set are scored in one batched pass.

    Every set draws its hypotheses from the same uniform numbers (scaled to its size), so a
    set's fit is the one :func:`fit_line_robust` gives it alone, whatever else is in the batch.
    """
    r = _Ragged(point_sets)
    n_sets = len(r.counts)
    thr2 = np.asarray(thresholds, dtype=np.float64).reshape(n_sets)[r.owner] ** 2
    u = np.random.default_rng(seed).random((2, hypotheses))
    n = r.counts[:, None]
    i = np.minimum((u[0][None, :] * n).astype(np.int64), n - 1)
    j = (i + 1 + (u[1][None, :] * np.maximum(n - 1, 1)).astype(np.int64)) % n
    # Centred per set, so that distances of a few millimetres are not lost to rounding.
    mean = r.sums(r.points) / r.counts[:, None]
    p = r.points - mean[r.owner]
    a = p[r.starts[:, None] + i]                              # (S, H, d)
    d = p[r.starts[:, None] + j] - a
    norm = np.linalg.norm(d, axis=2)
    ok = norm > 1e-9
    d = d / np.where(ok, norm, 1.0)[:, :, None]
    # Squared distance of every point from each hypothesis line of its set, by batched matrix
    # products over the sets zero-padded to one length: |p - a|^2 - ((p - a) . d)^2. float32
    # is plenty for centimetre thresholds on centred points and halves the memory traffic.
    local = np.arange(len(p)) - r.starts[r.owner]
    padded = np.zeros((n_sets, int(r.counts.max()), p.shape[1]), np.float32)
    padded[r.owner, local] = p
    a32, d32 = a.astype(np.float32), d.astype(np.float32)
    along = padded @ d32.transpose(0, 2, 1) - np.einsum("shd,shd->sh", a32, d32)[:, None, :]
    dist2 = (np.einsum("snd,snd->sn", padded, padded)[:, :, None]
             - 2.0 * (padded @ a32.transpose(0, 2, 1))
             + np.einsum("shd,shd->sh", a32, a32)[:, None, :] - along**2)
    inside = (dist2 <= thr2[r.starts][:, None, None]) & ok[:, None, :]
    inside &= (np.arange(padded.shape[1])[None, :] < r.counts[:, None])[:, :, None]
    best = np.argmax(inside.sum(axis=1), axis=1)
    keep = inside[r.owner, local, best[r.owner]]
    few = (r.sums(keep.astype(np.int64)) < 2) | (r.counts < 3)
    keep = keep | few[r.owner]
    centroid, direction = _tls(r, keep)
    active = r.counts >= 3
    for _ in range(rounds):
        rel = r.points - centroid[r.owner]
        t = np.einsum("td,td->t", rel, direction[r.owner])
        perp = rel - t[:, None] * direction[r.owner]
        new = np.einsum("td,td->t", perp, perp) <= thr2
        changed = r.sums((new != keep).astype(np.int64)) > 0
        active &= changed & (r.sums(new.astype(np.int64)) >= 2)
        if not active.any():
            break
        keep = np.where(active[r.owner], new, keep)
        centroid, direction = _tls(r, keep)
    fits = _fits(r, keep, centroid, direction)
    masks = np.split(keep, r.starts[1:])
    return list(zip(fits, masks, strict=True))


def fit_line_robust(points: np.ndarray, threshold: float, rounds: int = 3,
                    hypotheses: int = 64, seed: int = 0) -> tuple[LineFit, np.ndarray]:
    """TLS line through the largest consensus of points (N, d): RANSAC, then refits.

    A hypothesis is the line through two points; its inliers lie within ``threshold`` (same
    units). The best consensus is refitted by TLS and its inliers recomputed ``rounds`` times.
    Returns the final fit and the inlier mask.
    """
    return fit_lines_robust([points], [threshold], rounds, hypotheses, seed)[0]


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


def _wrap_half(angle: float | np.ndarray, half: float) -> float | np.ndarray:
    """``angle`` modulo ``2 * half``, into (-half, half]."""
    w = half - np.mod(half - np.asarray(angle, dtype=np.float64), 2.0 * half)
    return float(w) if np.ndim(w) == 0 else w


def wrap_axial(angle: float | np.ndarray) -> float | np.ndarray:
    """Wrap an axial angle (radians) into (-pi/2, pi/2]."""
    return _wrap_half(angle, np.pi / 2)


def wrap_axial_deg(angle_deg: float | np.ndarray) -> float | np.ndarray:
    """Wrap an axial angle (degrees: a yaw, or a difference of yaws) into (-90, 90], the range
    every yaw stairloc reports lies in."""
    return _wrap_half(angle_deg, 90.0)


def ransac_axial(angles: np.ndarray, weights: np.ndarray, tolerance_rad: float | np.ndarray,
                 support: np.ndarray | None = None) -> np.ndarray:
    """Inlier mask of the best-supported set of axial angles within a tolerance of one another.

    ``tolerance_rad`` may be one value or one per angle (a short line's angle is less certain).
    ``support`` is how much evidence each angle carries (a line's pixel count, say; default:
    ``weights``): the set with the most wins. ``weights`` (inverse variances) only average the
    set. Scoring sets by precision instead would let a few short, precise lines that agree
    by chance outvote a longer consensus. Every angle is tried as the hypothesis (there are
    few lines per frame), then the consensus is refitted with its weighted axial mean.
    """
    a = np.asarray(angles, dtype=np.float64)
    w = np.asarray(weights, dtype=np.float64)
    if len(a) == 0:
        return np.zeros(0, dtype=bool)
    score = w if support is None else np.asarray(support, dtype=np.float64)
    tol = np.broadcast_to(np.asarray(tolerance_rad, dtype=np.float64), a.shape)
    diff = np.abs(wrap_axial(a[:, None] - a[None, :]))
    total = (diff <= tol[None, :]) @ score
    best = diff[int(np.argmax(total))] <= tol
    mean, _ = axial_mean(a[best], w[best])
    refit = np.abs(wrap_axial(a - mean)) <= tol
    return refit if score[refit].sum() >= score[best].sum() else best
