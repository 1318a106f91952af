"""The depth noise of one frame, measured on its own flat surfaces.

The geometry's thresholds scale with the sensor's depth noise, modelled as a stereo camera's:
sigma(z) = ``noise_z2`` * z^2 (a constant disparity error; see
:class:`~stairloc.inference.geometry.depth.DepthSamplingConfig`). A fixed ``noise_z2`` is one
sensor's; a D435's baseline is half a D455's (twice the noise), filters and resolution change it
again, and a time-of-flight camera is another kind altogether. So the frame's own value is
measured where it matters, inside the region of interest: on a plane, inverse depth is exactly
affine in the pixel coordinates, so the residual of an affine fit of 1/z over a small window is
the noise alone (the fit :mod:`~stairloc.inference.geometry.scene_gravity` makes of its
patches). The windows are square, side by side (not overlapping), every pixel valid; the
median of their residual variances (most windows lie on treads, risers, floor or walls; those
across an edge are outliers) gives sigma of 1/z, which is ``noise_z2`` (1/m), since
sigma(z) = z^2 sigma(1/z).

Depth: metres along camera z; 0, NaN, inf or values outside [min_range, max_range] are holes.
Pixels (u, v) = (column, row).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stairloc.inference.geometry.scene_gravity import inverse_depth_planes, patch_sums


@dataclass(frozen=True)
class DepthNoise:
    """A frame's measured depth noise: sigma(z) = ``noise_z2`` * z^2 (1/m), from ``windows``
    flat windows."""

    noise_z2: float
    windows: int


def _median_chi2_over_dof(dof: int) -> float:
    """Median of chi^2(dof) / dof (Wilson-Hilferty): the median of residual variances is this
    fraction of the true variance, not 1."""
    return float((1.0 - 2.0 / (9.0 * dof)) ** 3)


def measure_depth_noise(depth: np.ndarray, roi: tuple[int, int, int, int] | None,
                        min_range_m: float, max_range_m: float, window_px: int = 7,
                        min_windows: int = 12) -> DepthNoise | None:
    """The depth noise of ``depth`` (H, W, metres) inside ``roi`` (x0, y0, x1, y1 pixels,
    x1/y1 exclusive; None: the whole image), or None where fewer than ``min_windows`` windows
    of ``window_px`` x ``window_px`` valid pixels fit there."""
    k = int(window_px)
    if k < 3 or k % 2 == 0:
        raise ValueError(f"window_px: expected an odd number >= 3, got {window_px}")
    h, w = depth.shape
    x0, y0, x1, y1 = roi if roi is not None else (0, 0, w, h)
    sums = patch_sums(depth[y0:y1, x0:x1], k, min_range_m, max_range_m)
    # Windows of valid pixels only: a hole's neighbours are often the sensor's worst.
    full = sums[:, 0] > k * k - 0.5          # (the counts are sums of means: not exact)
    if int(full.sum()) < min_windows:
        return None
    _, _, _, rss = inverse_depth_planes(sums[full], np.inf)
    dof = k * k - 3
    sigma_inv = float(np.sqrt(np.median(rss / dof) / _median_chi2_over_dof(dof)))
    if not np.isfinite(sigma_inv):
        return None
    return DepthNoise(sigma_inv, int(full.sum()))
