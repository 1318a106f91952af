"""A frame's depth noise measured on its flat surfaces: exact on planes, robust to edges and holes,
and what the geometry stage uses."""

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stairloc.inference.geometry.camera import Intrinsics
from stairloc.inference.geometry.noise import measure_depth_noise
from stairloc.inference.pipeline import Pipeline

H, W = 240, 320


def _plane_inverse_depth(a: float, bu: float, bv: float) -> np.ndarray:
    """Inverse depth (1/m) of a plane seen by a pinhole camera: affine in (u, v)."""
    v, u = np.mgrid[0:H, 0:W].astype(np.float64)
    return a + bu * (u - W / 2) + bv * (v - H / 2)


def _noisy(inv: np.ndarray, sigma_inv: float, seed: int = 0) -> np.ndarray:
    """Depth (m) with a stereo camera's noise: constant in inverse depth (1/m)."""
    return 1.0 / (inv + np.random.default_rng(seed).normal(0.0, sigma_inv, inv.shape))


@settings(max_examples=25, deadline=None)
@given(a=st.floats(0.2, 2.0), bu=st.floats(-5e-4, 5e-4), bv=st.floats(-1e-3, 1e-3),
       sigma=st.floats(2e-4, 1e-2), seed=st.integers(0, 1000))
def test_a_tilted_plane_gives_its_noise(a, bu, bv, sigma, seed):
    inv = _plane_inverse_depth(a, bu, bv)
    # Keep the whole plane within 0.1-8 m, its noise included (5 sigma): noise that carries a
    # pixel past the 10 m range makes it a hole, and one window short.
    floor = 0.12 + 5.0 * sigma
    if inv.min() < floor:
        inv = inv - inv.min() + floor
    noise = measure_depth_noise(_noisy(inv, sigma, seed), None, 0.1, 10.0)
    assert noise is not None and noise.windows == (H // 7) * (W // 7)
    assert noise.noise_z2 == pytest.approx(sigma, rel=0.06)


def test_steps_and_holes_do_not_move_it():
    # Horizontal depth edges every 20 rows (a staircase's nosings) and 25 % holes.
    inv = _plane_inverse_depth(0.5, 0.0, 0.0) + 0.05 * (np.arange(H)[:, None] // 20)
    depth = _noisy(inv, 0.002, seed=3)
    depth[np.random.default_rng(4).random(depth.shape) < 0.01] = 0.0   # ~40 % of windows
    noise = measure_depth_noise(depth, None, 0.1, 10.0)
    assert noise is not None
    assert noise.noise_z2 == pytest.approx(0.002, rel=0.15)
    # Without its edges removed the plain median of all pixels' scatter would be far off:
    # the edge windows alone have a spread of about 0.05 / m.
    assert noise.noise_z2 < 0.003


def test_only_the_region_is_measured():
    inv = _plane_inverse_depth(0.5, 0.0, 0.0)
    depth = _noisy(inv, 0.001)
    depth[:, W // 2:] = _noisy(inv, 0.006, seed=1)[:, W // 2:]
    left = measure_depth_noise(depth, (0, 0, W // 2, H), 0.1, 10.0)
    right = measure_depth_noise(depth, (W // 2, 0, W, H), 0.1, 10.0)
    assert left.noise_z2 == pytest.approx(0.001, rel=0.1)
    assert right.noise_z2 == pytest.approx(0.006, rel=0.1)


def test_too_few_valid_windows_is_none():
    depth = _noisy(_plane_inverse_depth(0.5, 0.0, 0.0), 0.002)
    assert measure_depth_noise(depth, (0, 0, 20, 20), 0.1, 10.0) is None   # 4 windows
    holes = depth.copy()
    holes[::3] = np.nan                        # every window has a hole
    assert measure_depth_noise(holes, None, 0.1, 10.0) is None
    assert measure_depth_noise(np.full((H, W), 12.0), None, 0.1, 10.0) is None  # out of range
    with pytest.raises(ValueError, match="window_px"):
        measure_depth_noise(depth, None, 0.1, 10.0, window_px=6)


def _frame(sigma_inv: float):
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 255, (H, W, 3), dtype=np.uint8)
    depth = _noisy(_plane_inverse_depth(0.4, 0.0, 0.002), sigma_inv).astype(np.float32)
    return rgb, depth, Intrinsics(300.0, 300.0, W / 2, H / 2, W, H)


def test_the_geometry_reads_depth_with_the_frame_noise():
    default = Pipeline()
    floor = default.config.depth.noise_z2
    d_default = default.localize(*_frame(3.0 * floor), roi=(0, 0, W, H)).extra["diagnostics"]
    assert d_default["noise_z2"] == floor and d_default["noise_z2_measured"] is None
    pipeline = Pipeline(dataclasses.replace(
        default.config, depth=dataclasses.replace(default.config.depth, noise_from_frame=True)))
    quiet = pipeline.localize(*_frame(0.5 * floor), roi=(0, 0, W, H))
    loud = pipeline.localize(*_frame(3.0 * floor), roi=(0, 0, W, H))
    d_quiet, d_loud = (r.extra["diagnostics"] for r in (quiet, loud))
    assert d_quiet["noise_z2_measured"] == pytest.approx(0.5 * floor, rel=0.1)
    assert d_quiet["noise_z2"] == floor                 # never below the configured value
    assert d_loud["noise_z2_measured"] == pytest.approx(3.0 * floor, rel=0.1)
    assert d_loud["noise_z2"] == d_loud["noise_z2_measured"]
