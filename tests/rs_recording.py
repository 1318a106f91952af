"""A RealSense viewer recording (.bag) written with rosbags' own ROS 1 writer, in librealsense's
layout (format version 3: streams under /device_0/sensor_S/<Stream>_I/, extrinsics from the
group's reference stream, depth units as an option), for the tests of
:mod:`stairloc.rosio.realsense_bag`. No real recording is in ../shared."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from stairloc.inference.geometry.camera import Intrinsics
from stairloc.inference.geometry.gravity import matrix_to_quaternion

DEPTH = "/device_0/sensor_0/Depth_0"
COLOUR = "/device_0/sensor_1/Color_0"
ACCEL = "/device_0/sensor_2/Accel_0"


@dataclass
class RecordedFrame:
    """One frameset: stamps (s), colour RGB (H, W, 3) uint8, depth in the depth camera (z,
    metres) and the accelerometer's reading in its own axes (m/s^2) or None."""

    t_colour: float
    t_depth: float
    rgb: np.ndarray
    depth_m: np.ndarray
    accel: np.ndarray | None = None


@dataclass
class Recording:
    """What the file says: the streams' intrinsics, each stream's extrinsics from the group's
    reference stream (stream_T_ref, 4 x 4), metres per depth unit."""

    colour: Intrinsics
    depth: Intrinsics
    colour_T_ref: np.ndarray  # noqa: N815 - 4 x 4, the reference's points into colour
    depth_T_ref: np.ndarray  # noqa: N815
    accel_T_ref: np.ndarray = field(default_factory=lambda: np.eye(4))  # noqa: N815
    depth_units: float | None = 0.001
    version: int = 3
    colour_encoding: str = "rgb8"
    streams: tuple[str, ...] = ("Depth", "Color")


def rgb_to_yuyv(rgb: np.ndarray) -> np.ndarray:
    """(H, W, 2) YUYV bytes of an RGB image (BT.601, studio range; each pair of pixels shares
    its chroma), as a RealSense colour stream in YUYV sends them."""
    f = rgb.astype(np.float64)
    y = 16 + 0.257 * f[..., 0] + 0.504 * f[..., 1] + 0.098 * f[..., 2]
    u = 128 - 0.148 * f[..., 0] - 0.291 * f[..., 1] + 0.439 * f[..., 2]
    v = 128 + 0.439 * f[..., 0] - 0.368 * f[..., 1] - 0.071 * f[..., 2]
    out = np.empty(rgb.shape[:2] + (2,), np.float64)
    out[..., 0] = y
    out[:, 0::2, 1] = 0.5 * (u[:, 0::2] + u[:, 1::2])
    out[:, 1::2, 1] = 0.5 * (v[:, 0::2] + v[:, 1::2])
    return np.clip(np.round(out), 0, 255).astype(np.uint8)


def write_recording(path: str | Path, rec: Recording, frames: list[RecordedFrame]) -> Path:
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC)
    t_ = ts.types
    Header, Time = t_["std_msgs/msg/Header"], t_["builtin_interfaces/msg/Time"]
    v3, quat = t_["geometry_msgs/msg/Vector3"], t_["geometry_msgs/msg/Quaternion"]

    def head(t: float, fid: str = "0") -> object:
        ns = int(round(t * 1e9))
        return Header(seq=0, stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id=fid)

    def info(intr: Intrinsics, model: str) -> object:
        roi = t_["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0,
                                                     do_rectify=False)
        return t_["sensor_msgs/msg/CameraInfo"](
            header=head(0.0), height=intr.height, width=intr.width, distortion_model=model,
            D=np.zeros(5), K=np.array([intr.fx, 0, intr.cx, 0, intr.fy, intr.cy, 0, 0, 1.0]),
            R=np.zeros(9), P=np.zeros(12), binning_x=0, binning_y=0, roi=roi)

    def transform(T: np.ndarray) -> object:
        q = matrix_to_quaternion(T[:3, :3])
        return t_["geometry_msgs/msg/Transform"](
            translation=v3(x=float(T[0, 3]), y=float(T[1, 3]), z=float(T[2, 3])),
            rotation=quat(x=q[0], y=q[1], z=q[2], w=q[3]))

    static = [("/file_version", "std_msgs/msg/UInt32", t_["std_msgs/msg/UInt32"](data=rec.version))]
    if "Depth" in rec.streams:
        static += [(f"{DEPTH}/info/camera_info", "sensor_msgs/msg/CameraInfo",
                    info(rec.depth, "Brown Conrady")),
                   (f"{DEPTH}/tf/0", "geometry_msgs/msg/Transform", transform(rec.depth_T_ref))]
    if "Color" in rec.streams:
        static += [(f"{COLOUR}/info/camera_info", "sensor_msgs/msg/CameraInfo",
                    info(rec.colour, "Inverse Brown Conrady")),
                   (f"{COLOUR}/tf/0", "geometry_msgs/msg/Transform", transform(rec.colour_T_ref))]
    if rec.depth_units is not None:
        static.append(("/device_0/sensor_0/option/Depth Units/value", "std_msgs/msg/Float32",
                       t_["std_msgs/msg/Float32"](data=rec.depth_units)))
    if any(f.accel is not None for f in frames):
        static.append((f"{ACCEL}/tf/0", "geometry_msgs/msg/Transform", transform(rec.accel_T_ref)))
    msgs = [(0, topic, mt, m) for topic, mt, m in static]
    for k, f in enumerate(frames):
        ns = 10**6 * (1 + 33 * k)
        if "Depth" in rec.streams:
            units = np.round(f.depth_m / (rec.depth_units or 0.001)).clip(0, 65535).astype("<u2")
            h, w = units.shape
            msgs.append((ns, f"{DEPTH}/image/data", "sensor_msgs/msg/Image", t_[
                "sensor_msgs/msg/Image"](header=head(f.t_depth), height=h, width=w,
                                         encoding="mono16", is_bigendian=0, step=2 * w,
                                         data=units.view(np.uint8).reshape(-1))))
        if "Color" in rec.streams:
            h, w = f.rgb.shape[:2]
            if rec.colour_encoding == "YUYV":
                data, step = rgb_to_yuyv(f.rgb), 2 * w
            else:
                data, step = np.ascontiguousarray(f.rgb), 3 * w
            msgs.append((ns + 10**5, f"{COLOUR}/image/data", "sensor_msgs/msg/Image", t_[
                "sensor_msgs/msg/Image"](header=head(f.t_colour), height=h, width=w,
                                         encoding=rec.colour_encoding, is_bigendian=0,
                                         step=step, data=data.reshape(-1))))
        if f.accel is not None:
            a = [float(x) for x in f.accel]
            zeros = np.zeros(9)
            msgs.append((ns + 2 * 10**5, f"{ACCEL}/imu/data", "sensor_msgs/msg/Imu", t_[
                "sensor_msgs/msg/Imu"](header=head(f.t_depth), orientation=quat(x=0.0, y=0.0, z=0.0,
                                                                               w=1.0),
                                       orientation_covariance=zeros, angular_velocity=v3(
                                           x=0.0, y=0.0, z=0.0),
                                       angular_velocity_covariance=zeros,
                                       linear_acceleration=v3(x=a[0], y=a[1], z=a[2]),
                                       linear_acceleration_covariance=zeros)))
    path = Path(path)
    with Writer(path) as writer:
        conns = {}
        for ns, topic, mt, m in sorted(msgs, key=lambda item: item[0]):
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, mt, typestore=ts)
            writer.write(conns[topic], ns, ts.serialize_ros1(m, mt))
    return path
