"""A D455-like depth sensor and colour-camera effects applied to exact renders.

Depth: stereo disparity d = f b / z with Gaussian disparity error (so the depth error grows with
z squared), holes on dark, specular and grazing surfaces, nothing beyond the maximum range, and
flying pixels (values between the two surfaces) at depth edges. Colour: exposure, blur, noise,
vignetting. Everything is drawn from the generator given, so a seed fixes the bytes.
"""

from __future__ import annotations

import cv2
import numpy as np

from stairloc.data.synth.scene import SensorConfig


def depth_sensor(z: np.ndarray, radiance: np.ndarray, cos_view: np.ndarray, shiny: np.ndarray,
                 fx: float, cfg: SensorConfig, rng: np.random.Generator) -> np.ndarray:
    """Exact z-depth (H, W) metres (0 = nothing) -> what the sensor reports (float32, 0 = hole).

    ``radiance`` (H, W) is the surface brightness in [0, 1], ``cos_view`` |cos| between the view
    ray and the normal, ``shiny`` marks specular surfaces.
    """
    h, w = z.shape
    hit = z > 0
    disparity = np.where(hit, fx * cfg.baseline_m / np.where(hit, z, 1.0), 0.0)
    noisy = disparity + rng.normal(0.0, cfg.disparity_noise_px, z.shape)
    with np.errstate(divide="ignore"):
        out = np.where(hit & (noisy > 0), fx * cfg.baseline_m / noisy, 0.0)

    # Flying pixels: where the exact depth jumps between 4-neighbours, the sensor's matching
    # window straddles both surfaces and reports something in between.
    edge = np.zeros((h, w), dtype=bool)
    other = np.zeros((h, w))
    for axis in (0, 1):
        for shift in (1, -1):
            nb = np.roll(z, shift, axis=axis)
            jump = hit & (nb > 0) & (np.abs(nb - z) > 0.08 * np.maximum(z, 1.0)) & (nb > z)
            take = jump & ~edge
            other[take] = nb[take]
            edge |= jump
    fly = edge & (rng.random((h, w)) < cfg.flying_pixel_probability)
    t = rng.uniform(0.2, 0.8, (h, w))
    out = np.where(fly, (1 - t) * out + t * other, out)

    holes = np.zeros((h, w), dtype=bool)
    holes |= (radiance < cfg.dark_hole_albedo) & (rng.random((h, w)) < cfg.hole_probability)
    # The more grazing the view, the likelier a hole (none at grazing_cos, p at 0).
    p_graze = cfg.hole_probability * np.clip(1.0 - cos_view / cfg.grazing_cos, 0.0, 1.0)
    holes |= rng.random((h, w)) < p_graze
    # The projector's pattern mirrored straight back by a shiny surface saturates the sensor.
    holes |= shiny & (cos_view > 0.995) & (rng.random((h, w)) < 0.5 * cfg.hole_probability)
    # Holes come in blobs, not single pixels: dilate a sparse random seed a little.
    speckle = rng.random((h, w)) < 0.002
    speckle = cv2.dilate(speckle.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    holes |= speckle
    out = np.where(holes | (out > cfg.max_range_m) | (out < cfg.min_range_m), 0.0, out)
    return out.astype(np.float32)


def colour_camera(linear: np.ndarray, exposure: float, blur_sigma: float, noise_sigma: float,
                  vignetting: float, rng: np.random.Generator) -> np.ndarray:
    """Linear radiance (H, W, 3) -> RGB uint8 through exposure, vignetting, blur, noise, gamma."""
    h, w = linear.shape[:2]
    img = (linear * exposure).astype(np.float32)
    u = ((np.arange(w, dtype=np.float32) - w / 2) / (w / 2)) ** 2
    v = ((np.arange(h, dtype=np.float32) - h / 2) / (h / 2)) ** 2
    r2 = v[:, None] + u[None, :]
    img *= (1.0 - vignetting * np.clip(r2 / 2.0, 0, 1))[..., None]
    if blur_sigma > 0.05:
        img = cv2.GaussianBlur(img, (0, 0), blur_sigma)
    img = np.clip(img, 0.0, 1.0) ** np.float32(1 / 2.2)
    img += np.float32(noise_sigma) * rng.standard_normal(img.shape, dtype=np.float32)
    return (np.clip(img, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)
