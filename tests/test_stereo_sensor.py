"""The active-stereo depth simulation (sensor.model: stereo) and the depth statistics that
compare it with real sensors."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from stairloc.benchmarks.depth_stats import (
    edge_widths_px,
    error_by_range,
    hole_fraction,
    transition_width,
    tread_roughness_mm,
)
from stairloc.cli import main
from stairloc.data.synth.render import render_scene
from stairloc.data.synth.scene import load_synth_config, sample_scene
from stairloc.data.synth.stereo import (
    align_to_colour,
    calibrate_subpixel,
    ir_intrinsics,
    match,
    surface_interior,
)
from stairloc.inference.common.errors import ConfigError
from stairloc.inference.geometry.camera import Intrinsics

from conftest import one_line_error

COLOUR = Intrinsics(382.0, 382.0, 319.5, 239.5, 640, 480)


def test_the_matcher_finds_a_known_shift_with_subpixel_precision():
    rng = np.random.default_rng(0)
    scene = rng.integers(0, 255, (120, 260), dtype=np.uint8)
    scene = np.repeat(np.repeat(scene, 2, axis=0), 2, axis=1)      # 2 px texture
    left = np.ascontiguousarray(scene[:, 40:360])
    right = np.ascontiguousarray(scene[:, 52:372])                  # 12 px disparity
    disp = match(left, right, 32)
    inner = disp[20:-20, 60:-20]
    assert np.median(inner) == pytest.approx(12.0, abs=0.1)
    assert (np.abs(inner - 12.0) < 0.5).mean() > 0.95
    assert (disp[:, :20] == 0).all()      # the left band where the search has no candidates


def test_alignment_moves_depth_by_the_offset_and_opens_holes_behind_edges():
    ir = ir_intrinsics(COLOUR, 87.0)
    h, w = 480, 640
    plane = np.full((h, w), 2.0, np.float32)
    out = align_to_colour(plane, ir, COLOUR, 0.05)
    assert np.allclose(out[out > 0], 2.0)
    # A fronto-parallel plane covers the colour image but for the strip the IR view misses.
    assert (out[:, 10:-30] > 0).all()
    # A box at 1 m in front of a wall at 3 m: the colour camera, 5 cm to the right, sees the
    # wall beside the box's right edge where the IR camera saw the box: a hole that wide.
    scene = np.full((h, w), 3.0, np.float32)
    scene[180:300, 250:350] = 1.0
    out = align_to_colour(scene, ir, COLOUR, 0.05)
    row = out[240]
    box = np.flatnonzero(np.isclose(row, 1.0))
    holes = np.flatnonzero(row[box[-1] + 1:box[-1] + 40] == 0)
    expected = COLOUR.fx * 0.05 * (1.0 / 1.0 - 1.0 / 3.0)          # 12.7 px
    assert abs(len(holes) - expected) <= 2


@pytest.fixture(scope="module")
def stereo_frame():
    cfg = load_synth_config("indoor", "stereo")
    return render_scene(sample_scene(cfg, 1, direction="up", distance_m=1.5, pitch_deg=10.0,
                                     with_stairs=True))


def test_stereo_depth_is_accurate_where_it_is_and_smears_edges(stereo_frame):
    f = stereo_frame
    ok = (f.depth > 0) & (f.depth_exact > 0)
    rel = np.abs(f.depth[ok] - f.depth_exact[ok]) / f.depth_exact[ok]
    assert np.median(rel) < 0.01 and ok.mean() > 0.6
    assert 0.1 < hole_fraction(f.depth) < 0.5
    segs = np.stack(f.visible_segments).reshape(-1, 4)
    smeared = np.median(edge_widths_px(f.depth, segs))
    sharp = np.median(edge_widths_px(f.depth_exact, segs))
    assert sharp < 1.0 and smeared > 2.0
    rough, n = tread_roughness_mm(f.depth, f.intrinsics, f.gravity_camera, f.part == 2)
    exact, _ = tread_roughness_mm(f.depth_exact, f.intrinsics, f.gravity_camera, f.part == 2)
    assert n > 200 and exact < 0.5 < 2.0 < rough < 15.0


def test_a_stereo_render_is_fixed_by_its_seed(stereo_frame):
    cfg = load_synth_config("indoor", "stereo")
    again = render_scene(sample_scene(cfg, 1, direction="up", distance_m=1.5, pitch_deg=10.0,
                                      with_stairs=True))
    assert np.array_equal(again.depth, stereo_frame.depth)


def _robust_sigma(x: np.ndarray) -> float:
    return 1.4826 * float(np.median(np.abs(x - np.median(x))))


def test_calibration_scales_the_matchers_subpixel_error_and_keeps_mismatches():
    rng = np.random.default_rng(3)
    h, w = 120, 200
    true = np.full((h, w), 10.0)
    # The matcher's error: correlated over a few pixels, 0.25 px, pulled towards whole pixels.
    err = cv2.GaussianBlur(rng.normal(0.0, 1.0, (h, w)), (0, 0), 2.0)
    err *= 0.25 / _robust_sigma(err)
    err[40:44, 50:60] = 2.0                       # a mismatch by two pixels
    disp = (true + err).astype(np.float32)
    disp[0:5, :] = 0.0                            # no match
    interior = np.ones((h, w), bool)
    interior[:, 150:] = False                     # near an edge: the matcher's own
    out = calibrate_subpixel(disp, true, interior, 0.08)
    inner = interior.copy()
    inner[0:5, :] = False
    inner[40:44, 50:60] = False
    assert _robust_sigma(out[inner] - 10.0) == pytest.approx(0.08, rel=0.05)
    # Its pattern is kept: the calibrated error is the matcher's, scaled.
    assert np.corrcoef(out[inner] - 10.0, err[inner])[0, 1] > 0.99
    assert np.array_equal(out[40:44, 50:60], disp[40:44, 50:60])
    assert np.array_equal(out[:, 150:], disp[:, 150:])
    assert (out[0:5, :] == 0).all()
    # A target at or above the matcher's own spread changes nothing.
    assert np.allclose(calibrate_subpixel(disp, true, interior, 0.5), disp)


def test_surface_interior_keeps_away_from_creases_and_jumps():
    h, w = 60, 80
    depth = np.full((h, w), 2.0)
    depth[:, 40:] = 3.0                            # a jump at column 40
    normal = np.zeros((h, w, 3))
    normal[..., 2] = -1.0
    normal[30:, :, 1] = 1.0                        # a crease at row 30
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
    depth[5, 5] = 0.0                              # a pixel without a hit
    inside = surface_interior(depth, normal, guard_px=3)
    row = inside[15]
    assert row[20] and row[50]
    assert not row[36:44].any() and row[35] and row[44]
    col = inside[:, 20]
    assert not col[26:34].any() and col[25] and col[34]
    assert not inside[2:9, 2:9].any() and inside[15, 10]
    # A floor seen at a grazing angle (depth growing 3 % a row) is one surface.
    floor = 2.0 * 1.03 ** np.arange(h)[:, None] * np.ones((1, w))
    flat = np.zeros((h, w, 3))
    flat[..., 1] = -1.0
    assert surface_interior(floor, flat, guard_px=3)[4:-4, 4:-4].all()


def test_transition_width_of_steps_ramps_and_noise():
    step = np.r_[np.zeros(10), np.ones(10)]
    assert transition_width(step) == pytest.approx(0.8)
    ramp = np.r_[np.zeros(8), np.linspace(0, 1, 6), np.ones(8)]   # 0 -> 1 over 5 px
    assert transition_width(ramp) == pytest.approx(4.0)
    noisy = step.copy()
    noisy[2] = 0.3                        # noise far from the edge does not widen it
    assert transition_width(noisy) == pytest.approx(0.8)
    assert transition_width(np.zeros(10)) is None


def test_tread_roughness_of_a_noisy_floor_is_its_noise():
    rng = np.random.default_rng(0)
    intr = Intrinsics(300.0, 300.0, 160.0, 120.0, 320, 240)
    v = np.arange(240, dtype=np.float64)[:, None] + np.zeros((1, 320))
    # A floor 0.7 m below a camera pitched down: z from the ray's slope; 3 mm noise along z.
    ray_y = (v - intr.cy) / intr.fy
    with np.errstate(divide="ignore"):
        z = np.where(ray_y > 0.05, 0.7 / ray_y, 0.0)
    noisy = np.where(z > 0, z + rng.normal(0, 0.003, z.shape), 0.0)
    rough, n = tread_roughness_mm(noisy, intr, np.array([0.0, 1.0, 0.0]),
                                  np.ones(z.shape, bool))
    assert n > 1000 and rough == pytest.approx(3.0 * 0.7 / 2.0, rel=0.35)


def test_error_by_range_recovers_a_known_noise_and_leaves_edges_out():
    rng = np.random.default_rng(1)
    # Three walls side by side at 1.5, 2.5 and 4.5 m (z); noise sigma = 0.004 z^2.
    exact = np.repeat(np.array([1.5, 2.5, 4.5]), 200)[None, :] * np.ones((300, 1))
    noisy = exact + rng.normal(0.0, 1.0, exact.shape) * 0.004 * exact**2
    # Flying pixels along both discontinuities: far off, but within 3 px of an edge.
    for col in (199, 200, 399, 400):
        noisy[:, col] = 9.0
    bands = {tuple(b["band_m"]): b for b in error_by_range(noisy.astype(np.float32),
                                                            exact.astype(np.float32))}
    for lo, hi, z in ((1.0, 2.0, 1.5), (2.0, 3.0, 2.5), (4.0, 6.0, 4.5)):
        b = bands[(lo, hi)]
        assert b["noise_z2"] == pytest.approx(0.004, rel=0.1)
        assert b["sigma_m"] == pytest.approx(0.004 * z**2, rel=0.1)
        assert abs(b["median_error_m"]) < 0.1 * b["sigma_m"]
        # Every pixel less than 3 px from a discontinuity (3 columns on each side) is out.
        assert b["pixels"] == 300 * (200 - 3 if z != 2.5 else 200 - 6)
    assert bands[(3.0, 4.0)]["pixels"] == 0 and bands[(3.0, 4.0)]["sigma_m"] is None


def test_sensor_model_is_checked(tmp_path, capsys):
    with pytest.raises(ConfigError, match="--sensor lidar: expected analytic or stereo"):
        load_synth_config("indoor", "lidar")
    bad = tmp_path / "s.yaml"
    bad.write_text("sensor: {model: sonar}\n")
    with pytest.raises(ConfigError, match=r"sensor\.model"):
        load_synth_config(bad)
    code = main(["synth", "--config", "indoor", "--sensor", "sonar", "--out",
                 str(tmp_path / "o")])                 # argparse's own choice check
    assert "--sensor: invalid choice: 'sonar'" in one_line_error(capsys, code)
    assert main(["bench", "depth", "--sensors", "sonar"]) == 2
    assert "--sensors: unknown sonar" in one_line_error(capsys)
