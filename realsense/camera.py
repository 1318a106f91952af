"""A live RealSense camera as a sequence of frames: colour, depth aligned to it by the SDK, the
colour stream's intrinsics, and gravity from the camera's accelerometer where it has one (D435i,
D455: an IMU; D415, D435: none).

The conversions (:func:`intrinsics_from_stream`, :func:`gravity_from_accel`,
:func:`frame_from_arrays`) take plain values, so they are tested without a camera;
:class:`RealSenseSource` opens one through ``pyrealsense2``.

Frames: the colour camera's optical frame (OpenCV: x right, y down, z forward), metres. An
accelerometer at rest reads the reaction to gravity (pointing up); gravity (down) is its
opposite, moved into the colour frame by the SDK's accel-to-colour extrinsics. A frame has no
pose (a camera alone does not know where it is), so its estimates are not fused into nodes.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np

from stairloc.inference.common.errors import InputError
from stairloc.inference.geometry.camera import realsense_intrinsics as intrinsics_from_stream
from stairloc.inference.geometry.gravity import gravity_from_accel, world_R_from_gravity
from stairloc.inference.sequence import SequenceFrame


def frame_from_arrays(index: int, time_ms: float, colour: np.ndarray, depth_units: np.ndarray,
                      depth_scale: float, colour_format: str = "rgb8",
                      gravity_cam: np.ndarray | None = None) -> SequenceFrame:
    """A :class:`SequenceFrame` from a RealSense frameset's arrays: colour (H, W, 3) uint8 in
    ``colour_format`` (rgb8 or bgr8), depth (H, W) uint16 aligned to it, ``depth_scale`` metres
    per unit, the frameset's time (ms); gravity (camera frame, down) where the IMU gave one."""
    if colour_format not in ("rgb8", "bgr8"):
        raise InputError(f"RealSense colour format {colour_format}: expected rgb8 or bgr8")
    colour = np.asarray(colour)
    depth_units = np.asarray(depth_units)
    if colour.ndim != 3 or colour.shape[2] != 3 or colour.shape[:2] != depth_units.shape:
        raise InputError(f"RealSense frame {index}: colour {colour.shape} and depth "
                         f"{depth_units.shape}: expected depth aligned to the colour image")
    rgb = colour if colour_format == "rgb8" else colour[:, :, ::-1]
    depth = depth_units.astype(np.float32) * np.float32(depth_scale)
    world_R = world_R_from_gravity(gravity_cam) if gravity_cam is not None else None
    return SequenceFrame(f"{index:06d}", float(time_ms) / 1000.0, np.ascontiguousarray(rgb),
                         depth, None, world_R)


class RealSenseSource:
    """Frames from the first (or the ``serial``) RealSense camera, ``max_frames`` of them (None:
    until interrupted): colour ``width`` x ``height`` at ``fps``, depth aligned to it, the
    accelerometer where the camera has one."""

    def __init__(self, width: int = 640, height: int = 480, fps: int = 30,
                 serial: str | None = None, max_frames: int | None = None) -> None:
        try:
            import pyrealsense2 as rs
        except ImportError as exc:
            raise InputError(f"a live RealSense needs the [realsense] extra: pip install "
                             f"'stairloc[realsense]' (pyrealsense2; here: {exc})") from None
        self._rs, self.max_frames = rs, max_frames
        devices = rs.context().query_devices()
        if len(devices) == 0:
            raise InputError("no RealSense camera is connected")
        config = rs.config()
        if serial:
            config.enable_device(serial)
        config.enable_stream(rs.stream.color, width, height, rs.format.rgb8, fps)
        config.enable_stream(rs.stream.depth, width, height, rs.format.z16, fps)
        self.has_imu = any(s.is_motion_sensor() for s in devices[0].query_sensors())
        if self.has_imu:
            config.enable_stream(rs.stream.accel)
        self._pipe = rs.pipeline()
        try:
            profile = self._pipe.start(config)
        except RuntimeError as exc:
            raise InputError(f"the RealSense camera did not start {width}x{height} at {fps} "
                             f"frames/s ({exc})") from None
        colour = profile.get_stream(rs.stream.color).as_video_stream_profile()
        i = colour.get_intrinsics()
        self.intrinsics = intrinsics_from_stream(i.fx, i.fy, i.ppx, i.ppy, i.width, i.height,
                                                 str(i.model).split(".")[-1], list(i.coeffs))
        self.depth_scale = profile.get_device().first_depth_sensor().get_depth_scale()
        self._align = rs.align(rs.stream.color)
        self._accel_R = None
        if self.has_imu:
            ex = profile.get_stream(rs.stream.accel).get_extrinsics_to(colour)
            self._accel_R = np.asarray(ex.rotation, dtype=np.float64).reshape(3, 3).T

    def __len__(self) -> int:
        return self.max_frames or 0

    def __iter__(self) -> Iterator[SequenceFrame]:
        rs = self._rs
        k = 0
        try:
            while self.max_frames is None or k < self.max_frames:
                frames = self._pipe.wait_for_frames()
                gravity = None
                if self.has_imu:
                    accel = frames.first_or_default(rs.stream.accel)
                    if accel:
                        d = accel.as_motion_frame().get_motion_data()
                        gravity = gravity_from_accel(np.array([d.x, d.y, d.z]), self._accel_R)
                aligned = self._align.process(frames)
                colour, depth = aligned.get_color_frame(), aligned.get_depth_frame()
                if not colour or not depth:
                    continue
                yield frame_from_arrays(k, frames.get_timestamp(),
                                        np.asanyarray(colour.get_data()),
                                        np.asanyarray(depth.get_data()), self.depth_scale,
                                        "rgb8", gravity)
                k += 1
        finally:
            self._pipe.stop()


def open_realsense(spec: str, max_frames: int | None = None) -> Any:
    """``realsense`` or ``realsense:SERIAL`` as a :class:`RealSenseSource`."""
    serial = spec.split(":", 1)[1] if ":" in spec else None
    return RealSenseSource(serial=serial, max_frames=max_frames)
