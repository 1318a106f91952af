"""Axial angle statistics and total-least-squares lines."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stairloc.inference.geometry.fitting import (
    axial_mean,
    fit_line,
    fit_line_robust,
    fit_lines_robust,
    ransac_axial,
    wrap_axial,
)


@settings(max_examples=200, deadline=None)
@given(st.floats(-89.9, 90.0), st.integers(0, 3), st.lists(st.floats(-0.5, 0.5), min_size=3,
                                                           max_size=20))
def test_axial_mean_is_the_line_direction_whatever_the_sign(theta_deg, flips, noise_deg):
    # theta and theta + 180 are one line: flipping some samples must not change the mean.
    theta = math.radians(theta_deg)
    samples = np.array([theta + math.radians(n) + (math.pi if i < flips else 0.0)
                        for i, n in enumerate(noise_deg)])
    mean, R = axial_mean(samples)
    assert -math.pi / 2 < mean <= math.pi / 2
    err = abs(wrap_axial(mean - theta))
    assert err <= math.radians(0.5) + 1e-9
    assert R > 0.99


def test_yaw_wrap_near_plus_minus_90():
    # Lines at +89 and -89 deg are 2 deg apart: their mean is 90, not 0.
    mean, _ = axial_mean(np.radians([89.0, -89.0, 89.5, -89.5]))
    assert abs(math.degrees(mean) - 90.0) < 1e-6   # the interval is (-90, 90]
    assert wrap_axial(math.radians(-90.0)) == math.pi / 2
    assert abs(wrap_axial(math.radians(135.0)) - math.radians(-45.0)) < 1e-12


def test_ransac_axial_rejects_outliers_across_the_wrap():
    angles = np.radians([88.0, -88.5, 89.0, 87.5, 30.0, -10.0])
    keep = ransac_axial(angles, np.ones(6), math.radians(4.0))
    assert keep.tolist() == [True, True, True, True, False, False]



def test_ransac_axial_picks_the_best_supported_set_not_the_most_precise():
    # Three short, precise clutter lines at 10.7 deg against five long nosings at -5.4 deg (the
    # benchmark frame that lost its flight this way): by precision the clutter wins; by support
    # (depth samples per line) the nosings do, and the precision only averages them.
    angles = np.radians([10.5, 10.7, 10.9, -5.4, -5.6, -5.2, -6.8, -4.4])
    se = np.radians([0.2, 0.3, 0.2, 0.5, 0.4, 0.4, 0.8, 1.4])
    samples = np.array([30, 28, 31, 180, 190, 120, 84, 58])
    tol = math.radians(6.0)
    by_precision = ransac_axial(angles, 1 / se**2, tol)
    assert by_precision.tolist() == [True] * 3 + [False] * 5
    by_support = ransac_axial(angles, 1 / se**2, tol, support=samples)
    assert by_support.tolist() == [False] * 3 + [True] * 5

def test_tls_line_is_orthogonal_regression():
    rng = np.random.default_rng(0)
    t = np.linspace(-1, 1, 200)
    d = np.array([math.cos(0.3), math.sin(0.3)])
    pts = t[:, None] * d + rng.normal(0, 0.01, (200, 2)) + [2.0, 1.0]
    fit = fit_line(pts)
    assert abs(abs(fit.direction @ d) - 1) < 1e-3
    assert abs(fit.length - 2.0) < 0.05
    assert 0.005 < fit.rms < 0.015
    # Its angle error estimate is the right size: about rms / (sqrt(n) * L / sqrt(12)).
    expected = 0.01 / (math.sqrt(200) * 2.0 / math.sqrt(12))
    assert 0.5 * expected < fit.angle_standard_error() < 2 * expected


def test_robust_line_ignores_gross_outliers():
    t = np.linspace(0, 1, 50)
    pts = np.column_stack((t, 0.5 * t, np.ones_like(t)))
    pts[::10, 2] += 0.5
    fit, keep = fit_line_robust(pts, 0.02)
    assert keep.sum() == 45
    assert fit.rms < 1e-9


@settings(max_examples=200, deadline=None)
@given(st.floats(-1e4, 1e4, allow_nan=False), st.integers(-50, 50))
def test_wrap_axial_deg_is_the_same_axis_in_minus_90_to_90(angle, turns):
    from stairloc.inference.geometry.fitting import wrap_axial, wrap_axial_deg

    w = wrap_axial_deg(angle)
    assert -90.0 < w <= 90.0
    assert abs(((w - angle) / 180.0) - round((w - angle) / 180.0)) < 1e-9
    assert wrap_axial_deg(w + 180.0 * turns) == pytest.approx(w, abs=1e-6) or abs(w) > 89.999
    assert math.degrees(wrap_axial(math.radians(angle))) == pytest.approx(w, abs=1e-6) or \
        abs(w) > 89.999
    assert wrap_axial_deg(-90.0) == 90.0 and wrap_axial_deg(270.0) == 90.0


@settings(max_examples=40, deadline=None)
@given(st.lists(st.integers(3, 60), min_size=2, max_size=6), st.integers(0, 2**16))
def test_a_robust_fit_does_not_depend_on_the_rest_of_the_batch(sizes, seed):
    """Each set's inliers and line are the ones it gets alone (a segment's 3D line must not
    change because another segment was detected in the same frame)."""
    rng = np.random.default_rng(seed)
    sets = []
    for n in sizes:
        t = np.linspace(0.0, 1.0, n)
        pts = np.column_stack((t, 0.3 * t, 2.0 + 0.1 * t)) + rng.normal(0, 0.004, (n, 3))
        pts[rng.random(n) < 0.25] += rng.normal(0, 0.2, 3)     # some gross outliers
        sets.append(pts)
    thresholds = [0.01] * len(sets)
    together = fit_lines_robust(sets, thresholds)
    for pts, (fit, inliers) in zip(sets, together, strict=True):
        alone, alone_inliers = fit_line_robust(pts, 0.01)
        np.testing.assert_array_equal(inliers, alone_inliers)
        np.testing.assert_allclose(fit.centroid, alone.centroid, atol=1e-12)
        assert abs(abs(float(fit.direction @ alone.direction)) - 1.0) < 1e-12
