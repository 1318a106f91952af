"""Step structure from ordered nosings: a regular staircase puts nosing i at
(s0 + n_i * run, h0 + n_i * rise) for integers n_i.

``s`` is the horizontal distance along the stair's run axis and ``h`` the height (up), both in
metres in the gravity-aligned ground frame. Fitting integer step indices, rather than taking
neighbours' differences, keeps the estimate right when a nosing is occluded or undetected (a
gap of two runs) and rejects lines that are not on the staircase.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class StepModel:
    """A fitted staircase profile. ``rise_m`` is signed: positive going up, away from the camera.

    ``index`` holds each inlier nosing's integer step number (the nearest inlier is 0);
    ``members`` the positions of the inliers in the input arrays, ordered by ``index``.
    """

    s0: float
    h0: float
    run_m: float
    rise_m: float
    index: np.ndarray
    members: np.ndarray
    run_se: float
    rise_se: float

    @property
    def n_steps(self) -> int:
        """Risers spanned from the first to the last inlier nosing, gaps included."""
        return int(self.index[-1] - self.index[0] + 1) if len(self.index) else 0


def _slope_fit(n: np.ndarray, y: np.ndarray, y_se: np.ndarray) -> tuple[float, float, float]:
    """Least-squares y = a + b n; returns (a, b, standard error of b).

    The standard error is the larger of the residual-based one and the one propagated from the
    per-point errors ``y_se``, so that two points (no residual) still get an honest error.
    """
    A = np.column_stack((np.ones_like(n), n))
    coef, *_ = np.linalg.lstsq(A, y, rcond=None)
    a, b = float(coef[0]), float(coef[1])
    sxx = float(np.sum((n - n.mean()) ** 2))
    if sxx <= 0:
        return a, b, float("inf")
    dof = len(n) - 2
    resid = y - (a + b * n)
    se_resid = float(np.sqrt(np.sum(resid**2) / dof / sxx)) if dof > 0 else 0.0
    se_prop = float(np.sqrt(np.sum(((n - n.mean()) / sxx) ** 2 * y_se**2)))
    return a, b, max(se_resid, se_prop)


def fit_step_model(s: np.ndarray, h: np.ndarray, s_se: np.ndarray, h_se: np.ndarray,
                   run_range: tuple[float, float], rise_range: tuple[float, float],
                   tolerance_m: float, max_gap: int = 3) -> StepModel | None:
    """Best regular-staircase explanation of nosings at (s, h), or None with fewer than 2 inliers.

    Every pair of nosings, divided into 1..max_gap steps, proposes a (run, rise) whose magnitudes
    must lie in the given ranges; each proposal assigns every nosing the nearest integer step
    and keeps those within ``tolerance_m`` in both s and h, one per step. The proposal with the
    most inliers (then the smallest residual) is refitted by least squares.
    """
    s, h = np.asarray(s, dtype=np.float64), np.asarray(h, dtype=np.float64)
    m = len(s)
    if m < 2:
        return None
    i, j = np.triu_indices(m, k=1)
    k = np.arange(1, max_gap + 1, dtype=np.float64)
    anchor = np.repeat(i, max_gap)
    run = (np.abs(s[j] - s[i])[:, None] / k[None, :]).reshape(-1)
    rise = (((h[j] - h[i]) * np.sign(s[j] - s[i]))[:, None] / k[None, :]).reshape(-1)
    ok = ((run >= run_range[0]) & (run <= run_range[1]) & (np.abs(rise) >= rise_range[0])
          & (np.abs(rise) <= rise_range[1]))
    if not ok.any():
        return None
    anchor, run, rise = anchor[ok], run[ok], rise[ok]

    ds = s[None, :] - s[anchor][:, None]                          # (C, m)
    n = np.rint(ds / run[:, None])
    res_s = ds - n * run[:, None]
    res_h = h[None, :] - h[anchor][:, None] - n * rise[:, None]
    # A tolerance wider than a fraction of a step would let a sub-multiple of the true run fit
    # the same nosings: cap it at a fifth of the proposed run and rise.
    tol_s = np.minimum(tolerance_m, 0.2 * run)[:, None]
    tol_h = np.minimum(tolerance_m, 0.2 * np.abs(rise))[:, None]
    inl = (np.abs(res_s) <= tol_s) & (np.abs(res_h) <= tol_h)
    cost = np.where(inl, np.abs(res_s) / tol_s + np.abs(res_h) / tol_h, np.inf)
    # One nosing per step index: for duplicates keep the lowest-cost one. Among proposals with
    # as many nosings, the one with the fewest empty steps (then the smallest residual) wins.
    best_c, best_key = -1, (-1, -np.inf, -np.inf)
    counts = inl.sum(axis=1)
    for c in np.argsort(-counts, kind="stable")[: 64]:
        if counts[c] < max(best_key[0], 2):
            break
        idx = np.flatnonzero(inl[c])
        order = idx[np.lexsort((cost[c, idx], n[c, idx]))]
        _, first = np.unique(n[c, order], return_index=True)
        chosen = order[first]
        span = float(n[c, chosen].max() - n[c, chosen].min() + 1)
        key = (len(chosen), -(span - len(chosen)), -float(cost[c, chosen].sum()))
        if key > best_key:
            best_c, best_key, best_members = c, key, chosen
    if best_c < 0 or best_key[0] < 2:
        return None
    members = best_members
    steps = n[best_c, members]
    order = np.argsort(steps)
    members, steps = members[order], steps[order] - steps[order][0]
    s0, run_fit, run_se = _slope_fit(steps, s[members], s_se[members])
    h0, rise_fit, rise_se = _slope_fit(steps, h[members], h_se[members])
    return StepModel(s0, h0, run_fit, rise_fit, steps.astype(int), members, run_se, rise_se)
