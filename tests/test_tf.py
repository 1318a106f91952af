"""The TF tree (stairloc.rosio.tf): chains composed in the right order, dynamic edges
interpolated as tf2 does, and every mistake named. Transforms are parent_T_child, metres; no
rosbags needed."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stairloc.inference.common.errors import InputError
from stairloc.inference.geometry.gravity import matrix_to_quaternion, quaternion_to_matrix
from stairloc.rosio.tf import TransformTree, slerp


def _T(yaw_deg: float = 0.0, xyz=(0.0, 0.0, 0.0), axis=(0.0, 0.0, 1.0)) -> np.ndarray:
    a = np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis)
    h = math.radians(yaw_deg) / 2
    T = np.eye(4)
    T[:3, :3] = quaternion_to_matrix(np.array([*(a * math.sin(h)), math.cos(h)]))
    T[:3, 3] = xyz
    return T


unit = st.floats(-1.0, 1.0)


@settings(max_examples=40, deadline=None)
@given(yaws=st.lists(st.floats(-180, 180), min_size=4, max_size=4),
       xyz=st.lists(st.tuples(unit, unit, unit), min_size=4, max_size=4),
       axes=st.lists(st.tuples(unit, unit, unit).filter(lambda v: np.linalg.norm(v) > 0.1),
                     min_size=4, max_size=4))
def test_a_chain_is_the_product_of_its_edges_from_either_end(yaws, xyz, axes):
    # map -> odom -> base -> cam, and map -> marker on another branch.
    T = [_T(y, p, a) for y, p, a in zip(yaws, xyz, axes, strict=True)]
    tree = TransformTree()
    tree.add("map", "odom", 1.0, T[0])
    tree.add("odom", "base", 1.0, T[1])
    tree.add("base", "cam", 0.0, T[2], static=True)
    tree.add("/map", "marker", 1.0, T[3])                 # ROS 1's leading slash is the same
    np.testing.assert_allclose(tree.lookup("map", "cam", 1.0, 0.02), T[0] @ T[1] @ T[2],
                               atol=1e-9)
    np.testing.assert_allclose(tree.lookup("cam", "map", 1.0, 0.02),
                               np.linalg.inv(T[0] @ T[1] @ T[2]), atol=1e-9)
    np.testing.assert_allclose(tree.lookup("marker", "base", 1.0, 0.02),
                               np.linalg.inv(T[3]) @ T[0] @ T[1], atol=1e-9)
    np.testing.assert_allclose(tree.lookup("odom", "odom", 1.0, 0.02), np.eye(4), atol=1e-12)


def test_dynamic_edges_are_interpolated_and_not_extrapolated_beyond_max_dt():
    tree = TransformTree()
    tree.add("odom", "base", 2.0, _T(90.0, (2.0, 0.0, 0.0)))
    tree.add("odom", "base", 1.0, _T(0.0, (0.0, 0.0, 0.0)))      # out of order is fine
    tree.add("base", "cam", 0.0, _T(0.0, (0.0, 0.0, 0.5)), static=True)
    mid = tree.lookup("odom", "cam", 1.5, 0.02)
    np.testing.assert_allclose(mid[:3, 3], [1.0, 0.0, 0.5], atol=1e-12)
    yaw = math.degrees(math.atan2(mid[1, 0], mid[0, 0]))
    assert yaw == pytest.approx(45.0, abs=1e-9)                  # slerp: half the angle
    assert tree.lookup("odom", "cam", 2.015, 0.02) is not None   # nearest within max_dt
    assert tree.lookup("odom", "cam", 2.05, 0.02) is None
    assert tree.lookup("odom", "cam", 0.95, 0.02) is None
    # A static edge holds at any time.
    assert tree.lookup("base", "cam", 1e6, 0.02) is not None


def test_slerp_takes_the_shorter_arc_and_stays_unit():
    q0 = matrix_to_quaternion(_T(170.0)[:3, :3])
    q1 = -matrix_to_quaternion(_T(-170.0)[:3, :3])               # the same rotation, either sign
    q = slerp(q0, q1, 0.5)
    assert np.linalg.norm(q) == pytest.approx(1.0)
    R = quaternion_to_matrix(q)
    assert abs(math.degrees(math.atan2(R[1, 0], R[0, 0]))) == pytest.approx(180.0, abs=1e-9)
    np.testing.assert_allclose(slerp(q0, q0, 0.3), q0, atol=1e-12)


def test_mistakes_are_named():
    tree = TransformTree()
    tree.add("map", "odom", 0.0, np.eye(4))
    tree.add("cam_link", "cam", 0.0, np.eye(4), static=True)
    with pytest.raises(InputError, match=r"no frame 'world' \(the world frame\).*frames: cam, "
                                         r"cam_link, map, odom"):
        tree.check("world", "cam")
    with pytest.raises(InputError, match="'map' \\(tree of 'map'\\) and 'cam' \\(tree of "
                                         "'cam_link'\\) are not connected"):
        tree.check("map", "cam")
    with pytest.raises(InputError, match="frame 'odom' has two parents, 'map' and 'world'"):
        tree.add("world", "odom", 0.0, np.eye(4))
    loop = TransformTree()
    loop.add("a", "b", 0.0, np.eye(4))
    loop.add("b", "a", 0.0, np.eye(4))
    with pytest.raises(InputError, match="form a loop"):
        loop.check("a", "b")
