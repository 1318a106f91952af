"""A ROS bag's colour, aligned depth, camera info and pose topics as a sequence of frames.

One reader for ROS 1 bags (``.bag``) and ROS 2 bags (a folder with ``metadata.yaml``, SQLite or
MCAP storage): ``rosbags``' AnyReader (the ``[ros]`` extra), imported when a bag is opened.

- Colour: ``sensor_msgs/Image`` (rgb8, bgr8, rgba8, bgra8, mono8, YUYV, yuv422 = UYVY) or
  ``sensor_msgs/CompressedImage`` (JPEG, PNG).
- Depth, aligned to the colour image (a RealSense's ``aligned_depth_to_color``): ``Image``
  16UC1 / mono16 (depth units, ``depth_scale`` metres each) or 32FC1 (metres), or
  ``CompressedImage`` in the ``compressedDepth`` PNG format.
- Camera info (optional where ``intrinsics`` are given): the first ``sensor_msgs/CameraInfo``;
  its K and its plumb-bob / rational-polynomial D (OpenCV's order).
- Pose (optional): ``geometry_msgs/PoseStamped``, ``PoseWithCovarianceStamped``,
  ``TransformStamped`` or ``nav_msgs/Odometry``: world_T_camera, the pose of the *colour
  camera's optical frame* (OpenCV optical: x right, y down, z forward) in a world whose z is up
  (REP 103), metres. Or, from the TF tree (``/tf`` and ``/tf_static``, ``tf2_msgs/TFMessage``),
  the named camera frame in the named world frame (:mod:`stairloc.rosio.tf`), e.g. ``map`` and
  ``camera_color_optical_frame``.

- IMU (optional, for the frames without a pose): ``sensor_msgs/Imu``; gravity from its
  accelerometer, averaged over 50 ms around each frame, turned into the colour camera's frame by
  ``/tf_static`` where it links the two (else the IMU's axes are taken as the camera's, as a
  RealSense's ``camera_imu_optical_frame`` has them).

Times are the messages' header stamps (seconds). Each depth image is paired with the colour
image nearest in time within ``max_dt_s`` and gets the pose nearest within it (TUM's rule,
20 ms); a depth image without a colour partner is skipped, one without a pose is localized but
cannot be fused into stair nodes.
"""

from __future__ import annotations

import logging
import struct
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from stairloc.inference.common.errors import InputError
from stairloc.inference.geometry.camera import Intrinsics
from stairloc.inference.geometry.gravity import (
    gravity_from_accel,
    quaternion_to_matrix,
    world_R_from_gravity,
)
from stairloc.inference.sequence import MAX_DT_S, SequenceFrame
from stairloc.rosio.tf import TransformTree

log = logging.getLogger(__name__)

POSE_TYPES = ("geometry_msgs/msg/PoseStamped", "geometry_msgs/msg/PoseWithCovarianceStamped",
              "geometry_msgs/msg/TransformStamped", "nav_msgs/msg/Odometry")
IMAGE_TYPES = ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage")
INFO_TYPE = "sensor_msgs/msg/CameraInfo"
IMU_TYPE = "sensor_msgs/msg/Imu"
#: An IMU's samples within this of a frame are averaged for its gravity (s); a mean that is no
#: rest reading (a robot accelerating) gives none (``gravity_from_accel``).
IMU_WINDOW_S = 0.05
#: TF messages: tf2's, and ROS 1's older tf package's (the same fields).
TF_TYPES = ("tf2_msgs/msg/TFMessage", "tf/msg/tfMessage")
TF_TOPICS = ("/tf", "/tf_static")


COLOUR_ENCODINGS = ("rgb8", "bgr8", "rgba8", "bgra8", "mono8", "yuyv", "yuv422_yuy2", "yuv422",
                    "uyvy")
DEPTH_ENCODINGS = ("16uc1", "mono16", "32fc1")


@dataclass(frozen=True)
class BagTopics:
    """The topics to read: colour, aligned depth, and optionally camera info and pose. Colour,
    depth and camera info left None are guessed from the bag (:meth:`BagSequence.guess`)."""

    rgb: str | None = None
    depth: str | None = None
    info: str | None = None
    pose: str | None = None
    #: (world frame, camera frame): the pose from the TF tree instead of a pose topic.
    tf: tuple[str, str] | None = None
    #: With ``tf``: the robot base's frame on the floor (e.g. base_footprint), whose z in the
    #: world is each frame's ``floor_z``.
    tf_base: str | None = None
    #: A ``sensor_msgs/Imu`` topic: gravity for the frames without a pose, from its
    #: accelerometer (a RealSense's ``/camera/imu``).
    imu: str | None = None


def header_stamp(msg: Any) -> float:
    """A message's header stamp in seconds (ROS 1 and ROS 2 alike)."""
    stamp = msg.header.stamp
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def raw_stamp(raw: bytes, is2: bool) -> float | None:
    """A stamped message's header stamp (seconds) read from its serialized bytes, without
    deserializing the rest (an image's pixels): every stamped message starts with its header.
    ROS 2 (CDR): a 4-byte encapsulation header (bytes 0-1: 0x0000 big-, 0x0001 little-endian),
    then int32 sec and uint32 nanosec; ROS 1: uint32 seq, then uint32 secs and nsecs,
    little-endian. None where the bytes are not of that form."""
    if len(raw) < 12:
        return None
    if is2:
        if raw[0] != 0 or raw[1] not in (0, 1):
            return None
        sec, nsec = struct.unpack_from("<iI" if raw[1] == 1 else ">iI", raw, 4)
    else:
        _, sec, nsec = struct.unpack_from("<III", raw, 0)
    return float(sec) + 1e-9 * float(nsec)


def nearest_index(times: np.ndarray, t: float, max_dt: float) -> int | None:
    """Index of the time in sorted ``times`` nearest ``t``, if within ``max_dt``."""
    if not len(times):
        return None
    k = int(np.searchsorted(times, t))
    best = min((i for i in (k - 1, k) if 0 <= i < len(times)), key=lambda i: abs(times[i] - t))
    return best if abs(times[best] - t) <= max_dt else None


def decode_colour(msg: Any, topic: str) -> np.ndarray:
    """(H, W, 3) uint8 RGB of a colour Image or CompressedImage."""
    if hasattr(msg, "format"):                                   # CompressedImage
        img = cv2.imdecode(np.frombuffer(bytes(msg.data), np.uint8), cv2.IMREAD_COLOR)
        if img is None:
            raise InputError(f"{topic}: a compressed image ({msg.format!r}) that OpenCV cannot "
                             "decode")
        return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
    enc = msg.encoding.lower()
    channels = {"rgb8": 3, "bgr8": 3, "rgba8": 4, "bgra8": 4, "mono8": 1, "yuyv": 2,
                "yuv422_yuy2": 2, "yuv422": 2, "uyvy": 2}.get(enc)
    if channels is None:
        raise InputError(f"{topic}: colour encoding {msg.encoding!r} (expected rgb8, bgr8, "
                         "rgba8, bgra8, mono8, yuyv or yuv422)")
    if channels == 2 and msg.width % 2:
        raise InputError(f"{topic}: {msg.encoding} colour of an odd width ({msg.width}): each "
                         "pair of pixels shares its chroma")
    rows = np.frombuffer(bytes(msg.data), np.uint8).reshape(msg.height, msg.step)
    img = rows[:, :msg.width * channels].reshape(msg.height, msg.width, channels)
    # ROS's yuv422 is UYVY; YUYV is a RealSense recording's (and ROS's yuv422_yuy2).
    convert = {"bgr8": cv2.COLOR_BGR2RGB, "rgba8": cv2.COLOR_RGBA2RGB,
               "bgra8": cv2.COLOR_BGRA2RGB, "mono8": cv2.COLOR_GRAY2RGB,
               "yuyv": cv2.COLOR_YUV2RGB_YUY2, "yuv422_yuy2": cv2.COLOR_YUV2RGB_YUY2,
               "yuv422": cv2.COLOR_YUV2RGB_UYVY, "uyvy": cv2.COLOR_YUV2RGB_UYVY}.get(enc)
    return np.ascontiguousarray(cv2.cvtColor(img, convert) if convert is not None else img)


def decode_depth(msg: Any, topic: str, depth_scale: float) -> np.ndarray:
    """(H, W) float32 depth in metres (0 where none) of a depth Image or compressedDepth."""
    if hasattr(msg, "format"):                                   # compressedDepth: 12-byte
        raw = bytes(msg.data)                                    # header, then a 16-bit PNG
        img = cv2.imdecode(np.frombuffer(raw[12:], np.uint8), cv2.IMREAD_UNCHANGED)
        if img is None or img.dtype != np.uint16:
            raise InputError(f"{topic}: expected compressedDepth PNG (16-bit), got "
                             f"{msg.format!r}")
        return img.astype(np.float32) * np.float32(depth_scale)
    enc = msg.encoding.lower()
    dtype = {"16uc1": np.uint16, "mono16": np.uint16, "32fc1": np.float32}.get(enc)
    if dtype is None:
        raise InputError(f"{topic}: depth encoding {msg.encoding!r} (expected 16UC1, mono16 or "
                         "32FC1)")
    order = ">" if msg.is_bigendian else "<"
    data = np.frombuffer(bytes(msg.data), np.dtype(dtype).newbyteorder(order))
    per_row = msg.step // np.dtype(dtype).itemsize
    img = data.reshape(msg.height, per_row)[:, :msg.width].astype(np.float32)
    if dtype is np.uint16:
        return img * np.float32(depth_scale)
    return np.where(np.isfinite(img) & (img > 0), img, 0.0).astype(np.float32)


def intrinsics_from_info(msg: Any, topic: str) -> Intrinsics:
    """Intrinsics of a CameraInfo (K, and D where its model is OpenCV's)."""
    k = np.asarray(getattr(msg, "k", None) if hasattr(msg, "k") else msg.K, dtype=np.float64)
    d = list(getattr(msg, "d", None) if hasattr(msg, "d") else msg.D)
    if k.size != 9 or k[0] <= 0 or k[4] <= 0 or not msg.width or not msg.height:
        raise InputError(f"{topic}: a CameraInfo without a calibration (K = {k.tolist()})")
    model = msg.distortion_model
    if model not in ("plumb_bob", "rational_polynomial", "") and any(d):
        raise InputError(f"{topic}: distortion model {model!r} (expected plumb_bob or "
                         "rational_polynomial)")
    dist = tuple(float(x) for x in d) if any(d) else ()
    return Intrinsics(float(k[0]), float(k[4]), float(k[2]), float(k[5]), int(msg.width),
                      int(msg.height), dist)


def add_transforms(tree: TransformTree, msg: Any, static: bool) -> None:
    """Every transform of a ``tf2_msgs/TFMessage`` (``static``: of ``/tf_static``) into
    ``tree``."""
    for ts in msg.transforms:
        tree.add(ts.header.frame_id, ts.child_frame_id, header_stamp(ts), pose_matrix(ts),
                 static=static)


def pose_matrix(msg: Any) -> np.ndarray:
    """(4, 4) parent_T_child of a pose message (see :data:`POSE_TYPES`; world_T_camera) or of a
    bare ``geometry_msgs/Transform`` (a RealSense recording's extrinsics), metres."""
    if hasattr(msg, "transform"):
        p, q = msg.transform.translation, msg.transform.rotation
    elif hasattr(msg, "rotation"):                         # a bare geometry_msgs/Transform
        p, q = msg.translation, msg.rotation
    else:
        pose = msg.pose.pose if hasattr(msg.pose, "pose") else msg.pose
        p, q = pose.position, pose.orientation
    T = np.eye(4)
    T[:3, :3] = quaternion_to_matrix(np.array([q.x, q.y, q.z, q.w], dtype=np.float64))
    T[:3, 3] = [p.x, p.y, p.z]
    return T


def open_bag(path: Path) -> Any:
    """``rosbags``' reader of the bag at ``path``, opened (the caller closes it); without the
    [ros] extra, or for an unreadable bag, an InputError naming it."""
    try:
        from rosbags.highlevel import AnyReader
    except ImportError:
        raise InputError("reading ROS bags needs the [ros] extra: pip install "
                         "'stairloc[ros]' (rosbags)") from None
    try:
        reader = AnyReader([path])
        reader.open()
    except Exception as exc:  # rosbags raises its own error types for unreadable bags
        raise InputError(f"{path}: not a readable ROS bag ({exc})") from None
    return reader


def bag_topics(path: str | Path) -> list[str]:
    """The topic names of the bag at ``path``."""
    reader = open_bag(Path(path))
    try:
        return sorted({c.topic for c in reader.connections})
    finally:
        reader.close()


class BagSequence:
    """The frames of a bag (see the module docstring), in time order."""

    def __init__(self, path: str | Path, topics: BagTopics, intrinsics: Intrinsics | None = None,
                 depth_scale: float = 0.001, max_dt_s: float = MAX_DT_S) -> None:
        self.path, self.topics = Path(path), topics
        self.depth_scale, self.max_dt_s = depth_scale, max_dt_s
        if not self.path.exists():
            raise InputError(f"{self.path}: no such bag (a ROS 1 .bag file or a ROS 2 bag folder)")
        self._needs_info = intrinsics is None
        with self._open() as reader:
            conns = self._connections(reader)
            self.intrinsics = intrinsics or self._read_info(reader, conns)
            self._rgb_times = self._stamps(reader, conns["rgb"])
            self._depth_times = depth_times = self._stamps(reader, conns["depth"])
            self._pose_times, self._poses = self._read_poses(reader, conns.get("pose"))
            self._tf = self._read_tf(reader, conns["tf"]) if "tf" in conns else None
            self._imu_times, self._imu_accel = (self._read_imu(reader, conns)
                                                if "imu" in conns else (np.zeros(0), None))
        self._pairs = {}
        for t in depth_times:
            k = nearest_index(self._rgb_times, t, max_dt_s)
            if k is not None:
                self._pairs[t] = float(self._rgb_times[k])

    @contextmanager
    def _open(self) -> Iterator[Any]:
        """The bag, open; an unreadable one is an InputError naming it."""
        reader = open_bag(self.path)
        try:
            yield reader
        finally:
            reader.close()

    @staticmethod
    def _first(reader: Any, conns: list) -> Any | None:
        for conn, _, raw in reader.messages(connections=conns):
            return reader.deserialize(raw, conn.msgtype)
        return None

    def _kind(self, reader: Any, conns: list) -> str | None:
        """'colour' or 'depth' by an image topic's first message (None: empty or neither)."""
        msg = self._first(reader, conns)
        if msg is None:
            return None
        if hasattr(msg, "format"):
            return "depth" if "compresseddepth" in msg.format.lower() else "colour"
        enc = msg.encoding.lower()
        return "colour" if enc in COLOUR_ENCODINGS else "depth" if enc in DEPTH_ENCODINGS else None

    def guess(self, reader: Any, by_topic: dict[str, list]) -> BagTopics:
        """The topics left None, from what the bag holds: colour and depth images told apart by
        their encodings (``color``/``rgb`` and ``aligned`` in a name break ties), the camera
        info beside the colour topic. Ambiguous or missing: an InputError listing the topics."""
        t = self.topics
        have = ", ".join(f"{k} ({v[0].msgtype})" for k, v in sorted(by_topic.items()))
        kinds = {k: self._kind(reader, v) for k, v in by_topic.items()
                 if v[0].msgtype in IMAGE_TYPES and k not in (t.rgb, t.depth)}

        def pick(role: str, kind: str, prefer: tuple[str, ...]) -> str:
            found = sorted(k for k, v in kinds.items() if v == kind)
            liked = [k for k in found if any(w in k.lower() for w in prefer)]
            if len(liked) == 1 or len(found) == 1:
                return (liked or found)[0]
            why = "none" if not found else f"several ({', '.join(found)})"
            raise InputError(f"{self.path}: which topic is the {role}? {why} of its image topics "
                             f"could be; name it (topics: {have})")

        rgb = t.rgb or pick("colour image (--rgb-topic)", "colour", ("color", "colour", "rgb"))
        depth = t.depth or pick("aligned depth (--depth-topic)", "depth", ("aligned",))
        info = t.info
        if info is None and self._needs_info:
            infos = sorted(k for k, v in by_topic.items() if v[0].msgtype == INFO_TYPE)
            beside = [k for k in infos if k.rsplit("/", 1)[0] == rgb.rsplit("/", 1)[0]]
            if len(beside) != 1 and len(infos) != 1:
                raise InputError(f"{self.path}: which CameraInfo belongs to {rgb}? name it "
                                 f"(--info-topic) or give the intrinsics (topics: {have})")
            info = (beside or infos)[0]
        return BagTopics(rgb, depth, info, t.pose, t.tf, t.tf_base, t.imu)

    def _connections(self, reader: Any) -> dict[str, list]:
        by_topic: dict[str, list] = {}
        for c in reader.connections:
            by_topic.setdefault(c.topic, []).append(c)
        if None in (self.topics.rgb, self.topics.depth) or (self.topics.info is None
                                                            and self._needs_info):
            self.topics = self.guess(reader, by_topic)
        wanted = {"rgb": (self.topics.rgb, IMAGE_TYPES), "depth": (self.topics.depth, IMAGE_TYPES),
                  "info": (self.topics.info, (INFO_TYPE,)),
                  "pose": (self.topics.pose, POSE_TYPES), "imu": (self.topics.imu, (IMU_TYPE,))}
        out = {}
        for role, (topic, types) in wanted.items():
            if topic is None:
                continue
            conns = by_topic.get(topic)
            if not conns:
                have = ", ".join(sorted(by_topic)) or "none"
                raise InputError(f"{self.path}: no topic {topic!r} for the {role} (topics: "
                                 f"{have})")
            if conns[0].msgtype not in types:
                raise InputError(f"{self.path}: topic {topic!r} is {conns[0].msgtype}, expected "
                                 f"{' or '.join(types)}")
            out[role] = conns
        if self.topics.tf is not None:
            if self.topics.pose is not None:
                raise InputError(f"{self.path}: a pose topic or the TF tree, not both")
            tf = [c for name in TF_TOPICS for c in by_topic.get(name, [])
                  if c.msgtype in TF_TYPES]
            if not tf:
                have = ", ".join(sorted(by_topic)) or "none"
                raise InputError(f"{self.path}: no /tf or /tf_static ({TF_TYPES[0]}) for the "
                                 f"pose from the TF tree (topics: {have})")
            out["tf"] = tf
        return out

    def _read_info(self, reader: Any, conns: dict[str, list]) -> Intrinsics:
        if "info" not in conns:
            raise InputError(f"{self.path}: give the camera info topic or the intrinsics")
        for conn, _, raw in reader.messages(connections=conns["info"]):
            return intrinsics_from_info(reader.deserialize(raw, conn.msgtype), conn.topic)
        raise InputError(f"{self.path}: topic {self.topics.info!r} has no message")

    @staticmethod
    def _message_stamp(reader: Any, conn: Any, raw: bytes) -> float:
        """The header stamp, from the bytes where they allow it (opening a bag reads every
        image message's stamp; deserializing each one costs as much as reading it)."""
        t = raw_stamp(raw, bool(getattr(reader, "is2", True)))
        return t if t is not None else header_stamp(reader.deserialize(raw, conn.msgtype))

    @classmethod
    def _stamps(cls, reader: Any, conns: list) -> np.ndarray:
        return np.sort(np.array([cls._message_stamp(reader, c, raw)
                                 for c, _, raw in reader.messages(connections=conns)]))

    @staticmethod
    def _read_poses(reader: Any, conns: list | None) -> tuple[np.ndarray, list[np.ndarray]]:
        if not conns:
            return np.zeros(0), []
        items = sorted(((header_stamp(m), pose_matrix(m)) for m in
                        (reader.deserialize(raw, c.msgtype)
                         for c, _, raw in reader.messages(connections=conns))),
                       key=lambda item: item[0])
        return np.array([t for t, _ in items]), [T for _, T in items]

    @staticmethod
    def _read_tree(reader: Any, conns: list) -> TransformTree:
        """A tree of every transform on the TF connections ``conns`` (``/tf_static``'s
        static)."""
        tree = TransformTree()
        # (no connections given, rosbags' reader would yield every message of the bag)
        for c, _, raw in reader.messages(connections=conns) if conns else ():
            add_transforms(tree, reader.deserialize(raw, c.msgtype), c.topic == "/tf_static")
        return tree

    def _read_tf(self, reader: Any, conns: list) -> TransformTree:
        """Every transform of ``/tf`` and ``/tf_static``, checked to connect the world and
        camera frames asked for."""
        tree = self._read_tree(reader, conns)
        world, camera = self.topics.tf
        try:
            tree.check(world, camera)
            if self.topics.tf_base is not None:
                tree.check(world, self.topics.tf_base)
        except InputError as exc:
            raise InputError(f"{self.path}: {exc}") from None
        return tree

    def _read_imu(self, reader: Any, conns: dict[str, list]) -> tuple[np.ndarray, np.ndarray]:
        """The IMU's sample times and accelerometer readings (m/s^2) in the colour camera's
        frame. The IMU's axes in the camera's come from ``/tf_static`` where it links
        the two frames, else they are taken as the camera's (a RealSense's
        ``camera_imu_optical_frame`` has the optical axes), with a warning."""
        times, accel, imu_frame = [], [], ""
        for c, _, raw in reader.messages(connections=conns["imu"]):
            m = reader.deserialize(raw, c.msgtype)
            a = m.linear_acceleration
            times.append(header_stamp(m))
            accel.append((a.x, a.y, a.z))
            imu_frame = imu_frame or m.header.frame_id
        if not times:
            raise InputError(f"{self.path}: topic {self.topics.imu!r} has no message")
        order = np.argsort(times)
        a = np.asarray(accel, np.float64)[order]
        camera_R_imu = self._camera_R_imu(reader, conns, imu_frame)
        return np.asarray(times, np.float64)[order], a @ camera_R_imu.T

    def _camera_R_imu(self, reader: Any, conns: dict[str, list], imu_frame: str) -> np.ndarray:
        camera = self._first(reader, conns["rgb"]).header.frame_id
        tree = self._read_tree(reader, [c for c in reader.connections
                                        if c.topic == "/tf_static" and c.msgtype in TF_TYPES])
        try:
            tree.check(camera, imu_frame)
            return tree.lookup(camera, imu_frame, 0.0, self.max_dt_s)[:3, :3]
        except InputError:
            log.warning("%s: no /tf_static between the IMU's frame %r and the camera's %r: its "
                        "axes are taken as the camera's", self.path, imu_frame, camera)
            return np.eye(3)

    def imu_gravity(self, t: float) -> np.ndarray | None:
        """Gravity (unit, pointing down, camera optical frame) from the IMU's samples within
        :data:`IMU_WINDOW_S` of ``t``; None without an IMU, without samples there, or while
        their mean is no rest reading."""
        if self._imu_accel is None:
            return None
        near = np.abs(self._imu_times - t) <= IMU_WINDOW_S
        return gravity_from_accel(self._imu_accel[near].mean(axis=0)) if near.any() else None

    def __len__(self) -> int:
        return len(self._pairs)

    def __iter__(self) -> Iterator[SequenceFrame]:
        # Colour images are kept only until the depth images paired with them have been read.
        uses: dict[float, int] = {}
        for tc in self._pairs.values():
            uses[tc] = uses.get(tc, 0) + 1
        colour: dict[float, np.ndarray] = {}
        waiting: dict[float, np.ndarray] = {}     # depth stamp -> depth, its colour not yet read
        with self._open() as reader:
            conns = self._connections(reader)
            for conn, _, raw in reader.messages(connections=conns["rgb"] + conns["depth"]):
                t = self._message_stamp(reader, conn, raw)
                if conn.topic == self.topics.rgb and uses.get(t, 0) > 0 and t not in colour:
                    colour[t] = decode_colour(reader.deserialize(raw, conn.msgtype), conn.topic)
                elif conn.topic == self.topics.depth and t in self._pairs:
                    waiting[t] = self._to_colour(decode_depth(
                        reader.deserialize(raw, conn.msgtype), conn.topic, self.depth_scale))
                for td in sorted(k for k in waiting if self._pairs[k] in colour):
                    tc = self._pairs[td]
                    yield self._frame(td, colour[tc], waiting.pop(td))
                    uses[tc] -= 1
                    if uses[tc] == 0:
                        del colour[tc]

    def _to_colour(self, depth: np.ndarray) -> np.ndarray:
        """The depth image as the colour camera sees it: here already aligned to it."""
        return depth

    def _frame(self, t: float, rgb: np.ndarray, depth: np.ndarray) -> SequenceFrame:
        size = (self.intrinsics.height, self.intrinsics.width)
        if rgb.shape[:2] != depth.shape or depth.shape != size:
            raise InputError(f"{self.path}: at {t:.6f} s the colour ({self.topics.rgb}) is "
                             f"{rgb.shape[1]}x{rgb.shape[0]}, the depth ({self.topics.depth}) "
                             f"{depth.shape[1]}x{depth.shape[0]} and the intrinsics "
                             f"{size[1]}x{size[0]}: expected depth aligned to the colour image")
        floor_z = None
        if self._tf is not None:
            pose, floor_z = self._tf.pose_and_floor(*self.topics.tf, self.topics.tf_base, t,
                                                    self.max_dt_s)
        else:
            k = nearest_index(self._pose_times, t, self.max_dt_s)
            pose = self._poses[k] if k is not None else None
        if pose is not None:
            rotation = pose[:3, :3]
        else:
            down = self.imu_gravity(t)
            rotation = None if down is None else world_R_from_gravity(down)
        return SequenceFrame(f"{t:.6f}", t, rgb, depth, pose, rotation, floor_z)

