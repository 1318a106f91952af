"""Projection and unprojection with K (and distortion): round trips and known values."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from stairloc.inference.geometry.camera import Intrinsics, project, unproject

INTR = Intrinsics(382.0, 381.0, 321.5, 238.25, 640, 480)
DIST = Intrinsics(382.0, 381.0, 321.5, 238.25, 640, 480, (-0.05, 0.02, 0.001, -0.0005, 0.0))

coord = st.floats(-2.0, 2.0, allow_nan=False)
depth = st.floats(0.2, 12.0, allow_nan=False)


def test_known_projection():
    # A point 2 m ahead, 0.5 m right, 0.25 m down lands at fx*x/z + cx, fy*y/z + cy.
    px = project(np.array([[0.5, 0.25, 2.0]]), INTR)
    np.testing.assert_allclose(px, [[382 * 0.25 + 321.5, 381 * 0.125 + 238.25]])
    P = unproject(np.array([[321.5, 238.25]]), np.array([3.0]), INTR)
    np.testing.assert_allclose(P, [[0.0, 0.0, 3.0]])


@settings(max_examples=200, deadline=None)
@given(coord, coord, depth)
def test_project_unproject_round_trip(x, y, z):
    P = np.array([[x, y, z]])
    for intr in (INTR, DIST):
        px = project(P, intr)
        back = unproject(px, np.array([z]), intr)
        # Distortion is inverted iteratively by OpenCV; sub-millimetre at these field angles.
        tol = 1e-9 if intr is INTR else 2e-4 * z
        if intr is DIST and np.hypot(x / z, y / z) > 0.8:
            continue  # far outside a real lens's field of view the model is not invertible
        np.testing.assert_allclose(back, P, atol=tol)


def test_points_behind_camera_are_not_finite():
    px = project(np.array([[0.1, 0.1, -1.0], [0.1, 0.1, 0.0]]), INTR)
    assert not np.isfinite(px).any()


DISTORTIONS = {
    4: (-0.05, 0.01, 0.001, -0.0008),
    5: (-0.05, 0.01, 0.001, -0.0008, 0.002),
    8: (0.12, -0.05, 0.001, -0.0008, 0.002, 0.15, -0.04, 0.01),
    12: (0.12, -0.05, 0.001, -0.0008, 0.002, 0.15, -0.04, 0.01, 0.002, -0.001, 0.001, 0.0005),
    14: (0.12, -0.05, 0.001, -0.0008, 0.002, 0.15, -0.04, 0.01, 0.002, -0.001, 0.001, 0.0005,
         0.003, -0.002),
}


@settings(max_examples=60, deadline=None)
@given(st.sampled_from(sorted(DISTORTIONS)), st.floats(-0.8, 0.8), st.floats(-0.6, 0.6),
       st.floats(0.3, 8.0))
def test_distorted_round_trip_for_every_coefficient_count(n, x_over_z, y_over_z, z):
    """unproject(project(P)) = P with 4, 5, 8, 12 and 14 coefficients (the thin-prism and
    tilt terms included), and project agrees with OpenCV's projectPoints."""
    import cv2

    intr = Intrinsics(600.0, 610.0, 320.0, 240.0, 640, 480, DISTORTIONS[n])
    p = np.array([[x_over_z * z, y_over_z * z, z]])
    px = project(p, intr)
    ref, _ = cv2.projectPoints(p.reshape(1, 1, 3), np.zeros(3), np.zeros(3), intr.K,
                               np.asarray(intr.dist))
    np.testing.assert_allclose(px, ref.reshape(1, 2), atol=1e-9)
    back = unproject(px, p[:, 2], intr)
    np.testing.assert_allclose(back, p, atol=2e-4 * z)


def test_distorted_points_behind_the_camera_are_not_finite():
    intr = Intrinsics(600.0, 600.0, 320.0, 240.0, 640, 480, DISTORTIONS[14])
    px = project(np.array([[0.1, 0.2, -1.0], [0.1, 0.2, 2.0]]), intr)
    assert not np.isfinite(px[0]).any() and np.isfinite(px[1]).all()
