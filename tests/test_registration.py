"""Depth registered from one camera to another (the SDK's align to colour): exact on planes
seen from a camera turned and shifted, the identity where the cameras are one."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from stairloc.inference.geometry.camera import Intrinsics
from stairloc.inference.geometry.registration import register_depth

COLOUR = Intrinsics(382.0, 382.0, 320.0, 240.0, 640, 480)
#: A D455's depth stream: 848 x 480, a wider field across than the colour's, narrower down.
DEPTH = Intrinsics(424.0, 424.0, 423.5, 239.5, 848, 480)


def rot(axis: str, deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return {"x": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]),
            "y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
            "z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])}[axis]


def pose(R: np.ndarray, t) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


@settings(max_examples=25, deadline=None)
@given(st.floats(-4, 4), st.floats(-4, 4), st.floats(-0.05, 0.05), st.floats(-0.03, 0.03),
       st.floats(-25, 25), st.floats(1.0, 4.0))
def test_registration_puts_a_plane_where_the_colour_camera_sees_it(ay, ax, tx, tz, tilt, dist):
    """A plane (normal tilted ``tilt`` deg about x, ``dist`` m ahead of the depth camera)
    registered to a colour camera turned and shifted: every colour pixel that gets depth has
    the plane's exact z along its own ray there (camera frames, metres)."""
    n_d = rot("x", tilt) @ np.array([0.0, 0.0, -1.0])          # toward the depth camera
    d_d = -dist                                                # n . p = d on the plane
    v, u = np.mgrid[0:DEPTH.height, 0:DEPTH.width]
    rays = np.stack(((u - DEPTH.cx) / DEPTH.fx, (v - DEPTH.cy) / DEPTH.fy, np.ones_like(u,
                                                                                      float)), -1)
    z_d = d_d / (rays @ n_d)
    T = pose(rot("y", ay) @ rot("x", ax), [tx, 0.004, tz])
    out = register_depth(z_d.astype(np.float32), DEPTH, COLOUR, T)
    n_c = T[:3, :3] @ n_d
    d_c = d_d + n_c @ T[:3, 3]
    vc, uc = np.mgrid[0:COLOUR.height, 0:COLOUR.width]
    rays_c = np.stack(((uc - COLOUR.cx) / COLOUR.fx, (vc - COLOUR.cy) / COLOUR.fy,
                       np.ones_like(uc, float)), -1)
    expected = d_c / (rays_c @ n_c)
    got = out > 0
    # Every colour pixel whose point the depth camera sees (a pixel in from its border) has it.
    p_c = expected[..., None] * rays_c
    p_d = (p_c - T[:3, 3]) @ T[:3, :3]
    u_d = DEPTH.fx * p_d[..., 0] / p_d[..., 2] + DEPTH.cx
    v_d = DEPTH.fy * p_d[..., 1] / p_d[..., 2] + DEPTH.cy
    seen = (u_d > 1) & (u_d < DEPTH.width - 2) & (v_d > 1) & (v_d < DEPTH.height - 2)
    assert seen.mean() > 0.5 and got[seen].mean() > 0.99
    assert not got[~seen & ((u_d < -2) | (u_d > DEPTH.width + 1) | (v_d < -2)
                            | (v_d > DEPTH.height + 1))].any()
    rel = np.abs(out[got] - expected[got]) / expected[got]
    # the nearest of the few depth pixels covering a colour pixel: within a pixel's slope
    assert np.percentile(rel, 99) < 0.01
    assert np.median(rel) < 0.002


def test_registration_with_the_identity_returns_the_depth_itself():
    rng = np.random.default_rng(3)
    depth = rng.uniform(0.5, 5.0, (COLOUR.height, COLOUR.width)).astype(np.float32)
    depth[rng.random(depth.shape) < 0.2] = 0.0
    out = register_depth(depth, COLOUR, COLOUR, np.eye(4))
    assert np.array_equal(out, depth)
