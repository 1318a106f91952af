"""A live RealSense as a frame source: its conversions on synthetic values (no camera needed),
and the device itself where pyrealsense2 and a camera are present."""

from __future__ import annotations

import importlib.util
import math

import numpy as np
import pytest

from stairloc.inference.geometry.gravity import ground_frame_from_pose
from stairloc.realsense.camera import frame_from_arrays, gravity_from_accel, intrinsics_from_stream


def test_stream_intrinsics_keep_opencv_distortion_and_drop_the_inverse_model(caplog):
    a = intrinsics_from_stream(615.2, 615.9, 321.4, 240.1, 640, 480, "brown_conrady",
                               [0.1, -0.2, 0.001, 0.002, 0.05])
    assert (a.fx, a.fy, a.cx, a.cy, a.width, a.height) == (615.2, 615.9, 321.4, 240.1, 640, 480)
    assert a.dist == (0.1, -0.2, 0.001, 0.002, 0.05)
    b = intrinsics_from_stream(615.2, 615.9, 321.4, 240.1, 640, 480, "inverse_brown_conrady",
                               [0.0] * 5)
    assert b.dist == () and not caplog.records
    c = intrinsics_from_stream(615.2, 615.9, 321.4, 240.1, 640, 480, "inverse_brown_conrady",
                               [0.01, 0, 0, 0, 0])
    assert c.dist == () and "not OpenCV's" in caplog.text


def test_gravity_is_the_opposite_of_a_rest_reading_in_the_colour_frame():
    # A camera pitched 20 deg down: at rest the accelerometer reads up, which in a y-down
    # frame tilted forward is -y and a little -z.
    p = math.radians(20)
    reading = 9.81 * np.array([0.0, -math.cos(p), math.sin(p)])
    g = gravity_from_accel(reading)
    np.testing.assert_allclose(g, [0.0, math.cos(p), -math.sin(p)], atol=1e-12)
    # The accel-to-colour rotation is applied (here 90 deg about z).
    Rz = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    np.testing.assert_allclose(gravity_from_accel(reading, Rz), Rz @ g, atol=1e-12)
    assert gravity_from_accel(np.array([0.0, -14.0, 0.0])) is None      # moving, not at rest
    assert gravity_from_accel(np.array([np.nan, 0, 0])) is None


@pytest.mark.parametrize("fmt", ["rgb8", "bgr8"])
def test_a_frameset_becomes_a_frame_with_metres_and_gravity(fmt):
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 255, (48, 64, 3), dtype=np.uint8)
    units = rng.integers(0, 5000, (48, 64), dtype=np.uint16)
    g = np.array([0.0, math.cos(0.3), -math.sin(0.3)])
    colour = rgb if fmt == "rgb8" else rgb[:, :, ::-1]
    f = frame_from_arrays(7, 1234.5, colour, units, 0.001, fmt, g)
    assert f.stem == "000007" and f.time_s == pytest.approx(1.2345) and f.world_T_camera is None
    np.testing.assert_array_equal(f.rgb, rgb)
    np.testing.assert_allclose(f.depth, units * 0.001, rtol=1e-6)
    # The orientation gives back the IMU's gravity, as a sequence's frames are read.
    R = f.world_R_camera
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    frame = ground_frame_from_pose(R, None, None)
    np.testing.assert_allclose(frame.gravity, g, atol=1e-12)
    assert frame.source == "imu"
    assert frame_from_arrays(0, 0.0, colour, units, 0.001, fmt).world_R_camera is None


def test_misaligned_or_odd_framesets_are_one_clear_error():
    from stairloc.inference.common.errors import InputError

    with pytest.raises(InputError, match="expected depth aligned to the colour image"):
        frame_from_arrays(0, 0.0, np.zeros((48, 64, 3), np.uint8), np.zeros((24, 32), np.uint16),
                          0.001)
    with pytest.raises(InputError, match="expected rgb8 or bgr8"):
        frame_from_arrays(0, 0.0, np.zeros((4, 4, 3), np.uint8), np.zeros((4, 4), np.uint16),
                          0.001, "yuyv")


def _camera_present() -> str | None:
    """Why the device test cannot run here, or None."""
    if importlib.util.find_spec("pyrealsense2") is None:
        return "pyrealsense2 is not installed (pip install 'stairloc[realsense]')"
    try:
        import pyrealsense2 as rs
    except ImportError as exc:
        return f"pyrealsense2 does not import here ({exc})"
    if len(rs.context().query_devices()) == 0:
        return "no RealSense camera is connected"
    return None


@pytest.mark.skipif(_camera_present() is not None, reason=str(_camera_present()))
def test_a_connected_camera_gives_aligned_frames():
    from stairloc.realsense.camera import RealSenseSource

    src = RealSenseSource(max_frames=3)
    frames = list(src)
    assert len(frames) == 3
    for f in frames:
        assert f.rgb.shape[:2] == f.depth.shape == (src.intrinsics.height, src.intrinsics.width)
        assert np.isfinite(f.depth).all() and (f.depth >= 0).all()


def test_without_the_extra_a_live_run_is_one_line(tmp_path, capsys, monkeypatch):
    import builtins

    from stairloc.cli import main

    real_import = builtins.__import__

    def no_realsense(name, *args, **kwargs):
        if name == "pyrealsense2":
            raise ImportError("No module named 'pyrealsense2'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_realsense)
    assert main(["run", "--source", "realsense", "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pip install 'stairloc[realsense]'" in err[0]
    assert not (tmp_path / "run").exists() and not (tmp_path / "run.partial").exists()
