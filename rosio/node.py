"""A thin ROS 2 node: RGB-D frames and camera poses in, stair nodes out.

Subscribes to a colour image (``sensor_msgs/Image`` or ``CompressedImage``), the depth image
aligned to it, its ``CameraInfo`` and the colour optical frame's pose in a world whose z is up
(``nav_msgs/Odometry``, ``geometry_msgs/PoseStamped`` or ``PoseWithCovarianceStamped``: what a
SLAM or odometry stack publishes, as :mod:`stairloc.rosio.bag` reads them). Each depth image is
paired with the colour image and the pose nearest in time (within 20 ms), localized (gravity and,
with ``floor_z``, the camera height from the pose) and fused into stair nodes
(:class:`~stairloc.inference.stair_nodes.StairNodeTracker`). Published, after every frame that
saw a staircase: ``~/stairs`` (``visualization_msgs/MarkerArray``, every confirmed node) and
``~/stair`` (one ``geometry_msgs/PoseWithCovarianceStamped`` per confirmed node); see
:mod:`stairloc.rosio.messages`.

:class:`StairNodeCore` does the work on message objects of any origin (``rclpy``'s, or
``rosbags``' when replaying a bag) and returns dicts, so all of it is tested without ROS; only
:func:`main` imports ``rclpy``, when it runs (``stairloc ros2``).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from stairloc.inference.common.errors import InputError
from stairloc.inference.geometry.camera import Intrinsics
from stairloc.inference.geometry.gravity import ground_frame_from_pose
from stairloc.inference.region_carry import localize_carried, region_carry_for
from stairloc.inference.sequence import MAX_DT_S, camera_pose_from_base
from stairloc.inference.stair_nodes import StairNodeTracker
from stairloc.rosio.bag import (
    add_transforms,
    decode_colour,
    decode_depth,
    header_stamp,
    intrinsics_from_info,
    nearest_index,
    pose_matrix,
)
from stairloc.rosio.messages import node_markers, node_pose
from stairloc.rosio.tf import TransformTree

#: With poses from TF, dynamic transforms older than this before the newest are forgotten (s).
TF_HORIZON_S = 10.0


@dataclass
class CoreOutput:
    """What one depth frame gave: the localization result, and the messages to publish (none
    when the frame was not localized or no node is confirmed yet)."""

    result: Any
    markers: dict | None = None
    poses: list[dict] = field(default_factory=list)


class StairNodeCore:
    """The node's work, without ROS. Feed it messages as they arrive, in any order; each call
    returns the :class:`CoreOutput` of every depth frame that could be completed by it (its
    colour image and pose within ``max_dt_s``, the camera info known). A depth frame waits for
    them until later colour images and poses show that none will come."""

    def __init__(self, pipeline: Any, frame_id: str = "map", floor_z: float | None = None,
                 depth_scale: float = 0.001, max_dt_s: float = MAX_DT_S, keep: int = 30,
                 tracker: StairNodeTracker | None = None, colour_topic: str = "colour",
                 depth_topic: str = "depth", base_T_camera: np.ndarray | None = None,
                 base_height_m: float = 0.0, tf_frames: tuple[str, str] | None = None,
                 tf_base: str | None = None) -> None:
        """``base_T_camera`` (4 x 4, metres): the poses are the robot base's (its odometry)
        and this is the colour optical frame in the base frame; each frame's camera height is
        then above the floor the base stands on (its origin ``base_height_m`` above it) unless
        ``floor_z`` names one floor. ``tf_frames`` (world, camera): the camera's pose comes
        from the TF tree (:meth:`on_tf`) instead of pose messages, as ``stairloc nodes --tf``
        reads it from a bag; ``tf_base`` then names the robot base's frame on the floor, whose
        world z is each frame's floor unless ``floor_z`` names one."""
        if tf_frames is not None and base_T_camera is not None:
            raise InputError("the camera's pose from TF or a base pose with base_to_camera, "
                             "not both (TF already holds the camera on the base)")
        if tf_base is not None and tf_frames is None:
            raise InputError("tf_base: only with the pose from TF (tf_world, tf_camera)")
        self.tf_frames, self.tf_base = tf_frames, tf_base
        self._tf = TransformTree()
        self._tf_newest = -np.inf
        self.pipeline, self.frame_id, self.floor_z = pipeline, frame_id, floor_z
        self.base_T_camera = (None if base_T_camera is None
                              else np.asarray(base_T_camera, dtype=np.float64).reshape(4, 4))
        self.base_height_m = float(base_height_m)
        self.depth_scale, self.max_dt_s = depth_scale, max_dt_s
        self.colour_topic, self.depth_topic = colour_topic, depth_topic
        self.tracker = tracker or StairNodeTracker()
        self.carry = region_carry_for(pipeline.config)
        self.intrinsics: Intrinsics | None = None
        self._colour: deque[tuple[float, Any]] = deque(maxlen=keep)
        self._poses: deque[tuple[float, np.ndarray]] = deque(maxlen=4 * keep)
        self._pending: deque[tuple[float, Any]] = deque(maxlen=keep)

    def on_info(self, msg: Any, topic: str = "camera_info") -> list[CoreOutput]:
        self.intrinsics = intrinsics_from_info(msg, topic)
        return self._drain()

    def on_pose(self, msg: Any) -> list[CoreOutput]:
        self._poses.append((header_stamp(msg), pose_matrix(msg)))
        return self._drain()

    def on_tf(self, msg: Any, static: bool = False) -> list[CoreOutput]:
        """A ``tf2_msgs/TFMessage`` of ``/tf`` (or, ``static``, of ``/tf_static``)."""
        add_transforms(self._tf, msg, static)
        if not static and msg.transforms:
            self._tf_newest = max(self._tf_newest, *(header_stamp(ts) for ts in msg.transforms))
        if np.isfinite(self._tf_newest):
            self._tf.forget_before(self._tf_newest - TF_HORIZON_S)
        return self._drain()

    def _tf_pose(self, t: float) -> tuple[np.ndarray, float | None] | None:
        """The camera's pose in the world at ``t`` from the TF tree and the floor's world z
        (from ``tf_base``), or None while the tree cannot give them."""
        world, camera = self.tf_frames
        try:
            self._tf.check(world, camera)
            if self.tf_base is not None:
                self._tf.check(world, self.tf_base)
        except InputError:
            return None                    # frames not (yet) connected
        pose, floor = self._tf.pose_and_floor(world, camera, self.tf_base, t, self.max_dt_s)
        if pose is None or (self.tf_base is not None and floor is None):
            return None                    # the tree does not reach t yet
        return pose, floor

    def on_colour(self, msg: Any) -> list[CoreOutput]:
        self._colour.append((header_stamp(msg), msg))  # decoded only when a depth image pairs
        return self._drain()

    def on_depth(self, msg: Any) -> list[CoreOutput]:
        self._pending.append((header_stamp(msg), msg))
        return self._drain()

    def _drain(self) -> list[CoreOutput]:
        out, waiting = [], deque(maxlen=self._pending.maxlen)
        newest_colour = max((s for s, _ in self._colour), default=-np.inf)
        newest_pose = (self._tf_newest if self.tf_frames is not None
                       else max((s for s, _ in self._poses), default=-np.inf))
        for t, msg in self._pending:
            colour, floor = self._pick(self._colour, t), None
            if self.tf_frames is not None:
                found = self._tf_pose(t)
                pose, floor = found if found is not None else (None, None)
            else:
                pose = self._pick(self._poses, t)
            if self.intrinsics is not None and colour is not None and pose is not None:
                out.append(self._process(t, msg, colour, pose, floor))
            elif min(newest_colour, newest_pose) <= t + self.max_dt_s or self.intrinsics is None:
                waiting.append((t, msg))          # its partners may still come
        self._pending = waiting
        return out

    def _process(self, t: float, msg: Any, colour: Any, pose: np.ndarray,
                 tf_floor_z: float | None = None) -> CoreOutput:
        rgb = decode_colour(colour, self.colour_topic)
        depth = decode_depth(msg, self.depth_topic, self.depth_scale)
        size = (self.intrinsics.height, self.intrinsics.width)
        if rgb.shape[:2] != size or depth.shape != size:
            raise InputError(f"{self.depth_topic}: at {t:.6f} s the colour is "
                             f"{rgb.shape[1]}x{rgb.shape[0]}, the depth "
                             f"{depth.shape[1]}x{depth.shape[0]} and the camera info "
                             f"{size[1]}x{size[0]}: expected depth aligned to the colour image")
        floor_z = tf_floor_z
        if self.base_T_camera is not None:   # the pose is the base's: the camera on it
            pose, floor_z = camera_pose_from_base(pose, self.base_T_camera, self.base_height_m)
        if self.floor_z is not None:         # one floor named for every frame
            floor_z = self.floor_z
        frame = ground_frame_from_pose(pose[:3, :3], pose, floor_z)
        result = localize_carried(self.pipeline, self.carry, rgb, depth, self.intrinsics, frame,
                                  pose)
        out = CoreOutput(result)
        if result.estimate is not None:
            self.tracker.update(result.estimate, pose, t)
            confirmed = self.tracker.confirmed
            if confirmed:
                out.markers = node_markers(confirmed, self.frame_id, t)
                out.poses = [node_pose(n, self.frame_id, t) for n in confirmed]
        return out

    def _pick(self, buffer: deque, t: float) -> Any | None:
        items = sorted(buffer, key=lambda item: item[0])
        k = nearest_index(np.array([s for s, _ in items]), t, self.max_dt_s)
        return items[k][1] if k is not None else None


def main(argv: list[str] | None = None) -> int:
    """Run the node (``stairloc ros2``; ROS 2 arguments such as ``--ros-args -p ...`` pass
    through). Parameters: ``bundle`` (default: the packaged one), ``precision``,
    ``colour_topic``, ``compressed`` (the colour topic is a CompressedImage), ``depth_topic``,
    ``info_topic``, ``pose_topic``, ``pose_type`` (``odometry``, ``pose`` or
    ``pose_with_covariance``: the colour optical frame's pose, world z up), ``base_to_camera``
    (a YAML as ``localize --extrinsics`` takes it: the poses are then the robot base's, e.g.
    ``/odom``, and this the camera on it), ``tf_world`` and ``tf_camera`` (both set: the
    camera's pose from ``/tf`` and ``/tf_static`` instead of ``pose_topic``, e.g. ``map`` and
    ``camera_color_optical_frame``), ``tf_base`` (with them: the base's frame on the floor,
    e.g. ``base_footprint``, giving each frame its floor), ``frame_id`` (default ``map``),
    ``floor_z`` (NaN: unknown; with ``base_to_camera``, the floor the base stands on),
    ``depth_scale``."""
    try:
        import rclpy
        from geometry_msgs.msg import Point, PoseStamped, PoseWithCovarianceStamped
        from nav_msgs.msg import Odometry
        from rclpy.node import Node
        from rclpy.qos import DurabilityPolicy, QoSProfile, qos_profile_sensor_data
        from sensor_msgs.msg import CameraInfo, CompressedImage, Image
        from tf2_msgs.msg import TFMessage
        from visualization_msgs.msg import Marker, MarkerArray
    except ImportError:
        raise InputError("stairloc ros2 needs a ROS 2 installation (rclpy and the common "
                         "message packages) sourced in this shell") from None
    from stairloc.inference.pipeline import Pipeline
    from stairloc.rosio.messages import fill_message

    rclpy.init(args=argv)
    node = Node("stairloc")
    p = {name: node.declare_parameter(name, default).value for name, default in (
        ("bundle", "default"), ("precision", ""), ("colour_topic", "/camera/color/image_raw"),
        ("depth_topic", "/camera/aligned_depth_to_color/image_raw"),
        ("info_topic", "/camera/color/camera_info"), ("pose_topic", "/odom"),
        ("pose_type", "odometry"),
        ("compressed", False), ("frame_id", "map"), ("floor_z", float("nan")),
        ("depth_scale", 0.001), ("base_to_camera", ""), ("tf_world", ""), ("tf_camera", ""),
        ("tf_base", ""))}
    if bool(p["tf_world"]) != bool(p["tf_camera"]):
        raise InputError("tf_world and tf_camera: give both (the camera's pose from TF) or "
                         "neither (from pose_topic)")
    tf_frames = (p["tf_world"], p["tf_camera"]) if p["tf_world"] else None
    base_T_camera, base_height = None, 0.0
    if p["base_to_camera"]:
        from stairloc.inference.frames import read_extrinsics

        base_T_camera, base_height = read_extrinsics(p["base_to_camera"])
    core = StairNodeCore(Pipeline.open(bundle=p["bundle"], precision=p["precision"] or None),
                         p["frame_id"], None if np.isnan(p["floor_z"]) else p["floor_z"],
                         p["depth_scale"], colour_topic=p["colour_topic"],
                         depth_topic=p["depth_topic"], base_T_camera=base_T_camera,
                         base_height_m=base_height, tf_frames=tf_frames,
                         tf_base=p["tf_base"] or None)
    markers_pub = node.create_publisher(MarkerArray, "~/stairs", 10)
    pose_pub = node.create_publisher(PoseWithCovarianceStamped, "~/stair", 10)

    def publishing(handler):
        def callback(msg: Any) -> None:
            for out in handler(msg):
                if out.markers is None:
                    continue
                markers_pub.publish(fill_message(MarkerArray(), out.markers,
                                                 {"markers": Marker, "points": Point}))
                for pose in out.poses:
                    pose_pub.publish(fill_message(PoseWithCovarianceStamped(), pose))
        return callback

    node.create_subscription(CameraInfo, p["info_topic"], publishing(core.on_info), 10)
    node.create_subscription(CompressedImage if p["compressed"] else Image, p["colour_topic"],
                             publishing(core.on_colour), qos_profile_sensor_data)
    node.create_subscription(Image, p["depth_topic"], publishing(core.on_depth),
                             qos_profile_sensor_data)
    pose_types = {"odometry": Odometry, "pose": PoseStamped,
                  "pose_with_covariance": PoseWithCovarianceStamped}
    if tf_frames is not None:
        latched = QoSProfile(depth=100, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        node.create_subscription(TFMessage, "/tf", publishing(core.on_tf), 100)
        node.create_subscription(TFMessage, "/tf_static",
                                 publishing(lambda m: core.on_tf(m, static=True)), latched)
    else:
        if p["pose_type"] not in pose_types:
            raise InputError(f"pose_type {p['pose_type']!r}: expected {', '.join(pose_types)}")
        node.create_subscription(pose_types[p["pose_type"]], p["pose_topic"],
                                 publishing(core.on_pose), 50)
    try:
        rclpy.spin(node)
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0
