"""A sequence folder (:mod:`stairloc.inference.sequence`) written as a ROS bag, with the topics a
RealSense driver and a SLAM system would record: to try ``stairloc nodes --bag`` without a
robot, and for the tests of :mod:`stairloc.rosio.bag`.

Topics (:data:`DEFAULT_TOPICS`): colour ``sensor_msgs/Image`` rgb8, aligned depth 16UC1 in
millimetres, ``sensor_msgs/CameraInfo`` with every colour image, and the camera's pose as
``geometry_msgs/PoseStamped`` (world_T_camera of the colour optical frame, world z up, metres),
or (``poses="tf"``) as a robot's TF tree: ``/tf`` with map -> odom and odom -> base_footprint
at every frame, ``/tf_static`` with base_footprint -> camera_link -> camera_color_optical_frame
(:data:`TF_FRAMES`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from stairloc.inference.common.errors import InputError
from stairloc.inference.geometry.gravity import matrix_to_quaternion
from stairloc.inference.sequence import FolderSequence
from stairloc.rosio.bag import BagTopics

DEFAULT_TOPICS = BagTopics(rgb="/camera/color/image_raw",
                           depth="/camera/aligned_depth_to_color/image_raw",
                           info="/camera/color/camera_info", pose="/camera/pose")
#: The IMU's topic and frame with ``camera_R_imu`` (:func:`write_bag`): a RealSense's.
IMU_TOPIC, IMU_FRAME = "/camera/imu", "camera_imu_optical_frame"
#: Bag formats: a ROS 1 .bag file, or a ROS 2 bag folder with MCAP or SQLite storage.
FORMATS = ("ros1", "ros2-mcap", "ros2-sqlite")
#: The TF tree's frames, root first, with ``poses="tf"``.
TF_FRAMES = ("map", "odom", "base_footprint", "camera_link", "camera_color_optical_frame")
#: Its fixed parts (parent_T_child, metres): odometry drift, and the optical frame's axes (x
#: right, y down, z forward) in camera_link's (x forward, z up). The camera on the robot
#: (base_footprint -> camera_link) is the first pose's, seen from a level base on the floor
#: under it, heading where the camera looks (:func:`_base_T_optical`).
MAP_T_ODOM = np.array([[0.0, -1.0, 0.0, 0.5], [1.0, 0.0, 0.0, -0.2], [0.0, 0.0, 1.0, 0.0],
                       [0.0, 0.0, 0.0, 1.0]])
LINK_T_OPTICAL = np.array([[0.0, 0.0, 1.0, 0.0], [-1.0, 0.0, 0.0, 0.015], [0.0, -1.0, 0.0, 0.0],
                           [0.0, 0.0, 0.0, 1.0]])


def _base_T_optical(world_T_camera: np.ndarray) -> np.ndarray:
    """The camera's optical frame in a level base frame on the floor (z = 0) right under it,
    its x axis the camera's heading (4 x 4, metres)."""
    forward = world_T_camera[:3, 2]
    heading = float(np.arctan2(forward[1], forward[0]))
    c, s = np.cos(heading), np.sin(heading)
    world_T_base = np.eye(4)
    world_T_base[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    world_T_base[:2, 3] = world_T_camera[:2, 3]
    return np.linalg.inv(world_T_base) @ world_T_camera


def _transform(t_: Any, head: Any, parent: str, child: str, T: np.ndarray) -> Any:
    """A TransformStamped of ``child`` in ``parent`` (4x4 parent_T_child, metres)."""
    q = matrix_to_quaternion(T[:3, :3])
    x, y, z = (float(v) for v in T[:3, 3])
    return t_["geometry_msgs/msg/TransformStamped"](
        header=head(parent), child_frame_id=child, transform=t_["geometry_msgs/msg/Transform"](
            translation=t_["geometry_msgs/msg/Vector3"](x=x, y=y, z=z),
            rotation=t_["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3])))


def _imu(t_: Any, head: Any, world_R_camera: np.ndarray, camera_R_imu: np.ndarray) -> Any:
    """An Imu message at rest: the accelerometer reads 9.81 m/s^2 along up (in the IMU's axes),
    no orientation (covariance -1, as a RealSense publishes)."""
    ax, ay, az = (float(v) for v in 9.81 * (camera_R_imu.T @ world_R_camera[2]))
    v3, cov = t_["geometry_msgs/msg/Vector3"], np.zeros(9)
    return t_["sensor_msgs/msg/Imu"](
        header=head(IMU_FRAME), orientation=t_["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0,
                                                                             z=0.0, w=1.0),
        orientation_covariance=np.r_[-1.0, np.zeros(8)], angular_velocity=v3(x=0.0, y=0.0, z=0.0),
        angular_velocity_covariance=cov,
        linear_acceleration=v3(x=ax, y=ay, z=az),
        linear_acceleration_covariance=cov)


def _messages(ts: Any, seq: FolderSequence, frame_id: str, poses: str = "topic",
              camera_R_imu: np.ndarray | None = None):
    """(topic, msgtype, time ns, message) of every frame, in time order."""
    t_ = ts.types
    Header, Time = t_["std_msgs/msg/Header"], t_["builtin_interfaces/msg/Time"]
    intr = seq.intrinsics
    k = [intr.fx, 0.0, intr.cx, 0.0, intr.fy, intr.cy, 0.0, 0.0, 1.0]
    p = [intr.fx, 0.0, intr.cx, 0.0, 0.0, intr.fy, intr.cy, 0.0, 0.0, 0.0, 1.0, 0.0]
    ros1 = "K" in t_["sensor_msgs/msg/CameraInfo"].__dataclass_fields__
    tf_msg = t_["tf2_msgs/msg/TFMessage"]
    base_T_optical, imu_static = None, False
    for f in seq:
        ns = int(round(f.time_s * 1e9))
        stamp = Time(sec=ns // 10**9, nanosec=ns % 10**9)
        head = (lambda fid, st=stamp: Header(seq=0, stamp=st, frame_id=fid)) if ros1 else (
            lambda fid, st=stamp: Header(stamp=st, frame_id=fid))
        h, w = f.depth.shape
        rgb = t_["sensor_msgs/msg/Image"](
            header=head(frame_id), height=h, width=w, encoding="rgb8", is_bigendian=0,
            step=3 * w, data=np.ascontiguousarray(f.rgb, dtype=np.uint8).reshape(-1))
        mm = np.round(f.depth * 1000.0).clip(0, 65535).astype("<u2")
        depth = t_["sensor_msgs/msg/Image"](
            header=head(frame_id), height=h, width=w, encoding="16UC1", is_bigendian=0,
            step=2 * w, data=mm.view(np.uint8).reshape(-1))
        calib = {"D" if ros1 else "d": np.zeros(5), "K" if ros1 else "k": np.array(k),
                 "R" if ros1 else "r": np.eye(3).reshape(-1), "P" if ros1 else "p": np.array(p)}
        roi = t_["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0,
                                                     do_rectify=False)
        info = t_["sensor_msgs/msg/CameraInfo"](header=head(frame_id), height=h, width=w,
                                                distortion_model="plumb_bob", binning_x=0,
                                                binning_y=0, roi=roi, **calib)
        yield DEFAULT_TOPICS.rgb, "sensor_msgs/msg/Image", ns, rgb
        yield DEFAULT_TOPICS.depth, "sensor_msgs/msg/Image", ns, depth
        yield DEFAULT_TOPICS.info, "sensor_msgs/msg/CameraInfo", ns, info
        if camera_R_imu is not None and f.world_T_camera is not None:
            if not imu_static and not np.allclose(camera_R_imu, np.eye(3)):
                imu_static = True   # the IMU's extrinsics, once (as a driver latches them)
                camera_T_imu = np.eye(4)
                camera_T_imu[:3, :3] = camera_R_imu
                yield "/tf_static", "tf2_msgs/msg/TFMessage", ns, tf_msg(transforms=[
                    _transform(t_, head, frame_id, IMU_FRAME, camera_T_imu)])
            yield IMU_TOPIC, "sensor_msgs/msg/Imu", ns, _imu(t_, head, f.world_T_camera[:3, :3],
                                                             camera_R_imu)
        if poses == "tf" and f.world_T_camera is not None:
            map_, odom, base, link, optical = TF_FRAMES
            if base_T_optical is None:
                base_T_optical = _base_T_optical(f.world_T_camera)
                yield "/tf_static", "tf2_msgs/msg/TFMessage", ns, tf_msg(transforms=[
                    _transform(t_, head, base, link,
                               base_T_optical @ np.linalg.inv(LINK_T_OPTICAL)),
                    _transform(t_, head, link, optical, LINK_T_OPTICAL)])
            odom_T_base = (np.linalg.inv(MAP_T_ODOM) @ f.world_T_camera
                           @ np.linalg.inv(base_T_optical))
            yield "/tf", "tf2_msgs/msg/TFMessage", ns, tf_msg(transforms=[
                _transform(t_, head, map_, odom, MAP_T_ODOM),
                _transform(t_, head, odom, base, odom_T_base)])
        elif poses == "topic" and f.world_T_camera is not None:
            q = matrix_to_quaternion(f.world_T_camera[:3, :3])
            x, y, z = (float(v) for v in f.world_T_camera[:3, 3])
            pose = t_["geometry_msgs/msg/Pose"](
                position=t_["geometry_msgs/msg/Point"](x=x, y=y, z=z),
                orientation=t_["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]))
            yield (DEFAULT_TOPICS.pose, "geometry_msgs/msg/PoseStamped", ns,
                   t_["geometry_msgs/msg/PoseStamped"](header=head("world"), pose=pose))


def write_bag(sequence: str | Path, out: str | Path, fmt: str = "ros1",
              depth_scale: float = 0.001, frame_id: str = "camera_color_optical_frame",
              poses: str = "topic", camera_R_imu: np.ndarray | None = None) -> Path:
    """Write the sequence folder ``sequence`` as a bag at ``out`` (``fmt``: :data:`FORMATS`;
    ``poses``: "topic", a PoseStamped topic, or "tf", a TF tree); returns ``out``.
    ``camera_R_imu``: also an IMU at rest at every frame with a pose (:data:`IMU_TOPIC`), its
    axes these in the camera's (3 x 3; other than identity, with their ``/tf_static``). The
    [ros] extra (rosbags) is needed."""
    if fmt not in FORMATS:
        raise InputError(f"bag format {fmt!r}: expected one of {', '.join(FORMATS)}")
    if poses not in ("topic", "tf"):
        raise InputError(f"poses {poses!r}: expected 'topic' or 'tf'")
    try:
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise InputError("writing ROS bags needs the [ros] extra: pip install "
                         "'stairloc[ros]' (rosbags)") from None
    out = Path(out)
    if out.exists():
        raise InputError(f"{out}: exists; a bag is written only where nothing is")
    seq = FolderSequence(sequence, depth_scale)
    if fmt == "ros1":
        from rosbags.rosbag1 import Writer
        from rosbags.typesys import get_types_from_msg
        ts = get_typestore(Stores.ROS1_NOETIC)
        if "tf2_msgs/msg/TFMessage" not in ts.types:        # not in rosbags' Noetic store
            ts.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms",
                                           "tf2_msgs/msg/TFMessage"))
        writer, serialize = Writer(out), ts.serialize_ros1
    else:
        from rosbags.rosbag2 import StoragePlugin, Writer
        ts = get_typestore(Stores.ROS2_HUMBLE)
        plugin = StoragePlugin.MCAP if fmt == "ros2-mcap" else StoragePlugin.SQLITE3
        writer, serialize = Writer(out, version=9, storage_plugin=plugin), ts.serialize_cdr
    with writer:
        conns: dict[str, Any] = {}
        for topic, msgtype, ns, msg in _messages(ts, seq, frame_id, poses, camera_R_imu):
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=ts)
            writer.write(conns[topic], ns, serialize(msg, msgtype))
    return out
