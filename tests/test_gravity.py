"""The gravity-aligned ground frame from a gravity vector, an IMU quaternion or extrinsics."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stairloc.inference.common.errors import InputError
from stairloc.inference.geometry.gravity import (
    ground_frame_from_extrinsics,
    ground_frame_from_gravity,
    ground_frame_from_imu,
    matrix_to_quaternion,
    quaternion_to_matrix,
)

angle = st.floats(-1.2, 1.2)


def _rot_x(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def test_default_frame_is_the_camera_frame():
    f = ground_frame_from_gravity()
    np.testing.assert_allclose(f.R, np.eye(3))
    np.testing.assert_allclose(f.to_ground([[1.0, 2.0, 3.0]]), [[1.0, 2.0, 3.0]])


@settings(max_examples=100, deadline=None)
@given(angle, angle)
def test_frame_is_orthonormal_and_aligned(pitch, roll):
    g = _rot_x(pitch) @ np.array([math.sin(roll), math.cos(roll), 0.0])
    f = ground_frame_from_gravity(g * 9.81)
    np.testing.assert_allclose(f.R.T @ f.R, np.eye(3), atol=1e-12)
    assert np.linalg.det(f.R) > 0
    np.testing.assert_allclose(f.gravity, g / np.linalg.norm(g), atol=1e-12)
    # x_G is the horizontal part of camera x; z_G points forward.
    assert f.R[0, 0] > 0 and f.R[2, 2] > 0


def test_pitched_camera_heights():
    # Camera pitched down 15 deg, 0.7 m up: a floor point straight ahead at 2 m is at height 0.
    p = math.radians(15)
    g = np.array([0.0, math.cos(p), math.sin(p)])     # world down seen from the pitched camera
    f = ground_frame_from_gravity(g, camera_height_m=0.7)
    # World point 2 m forward on the floor, seen from the pitched camera (axes rotated by p):
    y_c = 0.7 * math.cos(p) - 2 * math.sin(p)
    z_c = 2 * math.cos(p) + 0.7 * math.sin(p)
    h = f.height_above_floor(np.array([[0.0, y_c, z_c]]))
    assert abs(h[0]) < 1e-12


@settings(max_examples=100, deadline=None)
@given(st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(
    lambda q: np.linalg.norm(q) > 0.1))
def test_quaternion_round_trip(q):
    q = np.asarray(q) / np.linalg.norm(q)
    R = quaternion_to_matrix(q)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    q2 = matrix_to_quaternion(R)
    assert min(np.abs(q2 - q).max(), np.abs(q2 + q).max()) < 1e-9


def test_imu_and_extrinsics_agree_with_gravity():
    # A camera looking along base +x, 0.6 m up, pitched down 10 deg: OpenCV camera axes in base.
    p = math.radians(10)
    base_R_cam = np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]], dtype=float) @ _rot_x(-p)
    T = np.eye(4)
    T[:3, :3] = base_R_cam
    T[:3, 3] = [0.2, 0.0, 0.6]
    f_ext = ground_frame_from_extrinsics(T, base_height_m=0.05)
    assert f_ext.camera_height_m == pytest.approx(0.65)
    np.testing.assert_allclose(f_ext.gravity, [0.0, math.cos(p), math.sin(p)], atol=1e-12)
    f_imu = ground_frame_from_imu(matrix_to_quaternion(base_R_cam))
    np.testing.assert_allclose(f_imu.R, f_ext.R, atol=1e-12)


@pytest.mark.parametrize("bad", [(0, 0, 0), (np.nan, 1, 0)])
def test_bad_gravity_is_a_clear_error(bad):
    with pytest.raises(InputError, match="gravity"):
        ground_frame_from_gravity(bad)


def test_extrinsics_errors():
    with pytest.raises(InputError, match="4x4"):
        ground_frame_from_extrinsics(np.eye(3))
    T = np.eye(4)
    T[:3, :3] *= 2
    with pytest.raises(InputError, match="rotation"):
        ground_frame_from_extrinsics(T)
    with pytest.raises(InputError, match="above the floor"):
        ground_frame_from_extrinsics(np.eye(4))
