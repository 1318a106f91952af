"""A RealSense viewer (or SDK ``rs.recorder``) recording, ``.bag``, as a sequence of frames.

Such a file is a ROS 1 bag in librealsense's own topic layout (format version 3 and later):
each stream under ``/device_D/sensor_S/<Stream>_I/``, e.g. ``/device_0/sensor_1/Color_0``:

- ``.../image/data``: ``sensor_msgs/Image`` frames (depth ``mono16`` in depth units, colour
  ``rgb8``, ``bgr8``, ``rgba8``, ``bgra8`` or ``YUYV``), header stamps the frames' own times (ms
  turned into seconds);
- ``.../info/camera_info``: the stream's intrinsics; distortion by the SDK's names ("Brown
  Conrady" is OpenCV's; the "Inverse" and "Modified" models of colour streams are not and their
  coefficients, zero on D4xx colour streams, are dropped with a warning);
- ``.../tf/G``: ``geometry_msgs/Transform``, the stream's extrinsics from its group G's
  reference stream (the SDK's ``rs2_extrinsics`` from the reference to the stream: a point p
  of the reference's frame is R p + t in the stream's);
- ``/device_D/sensor_S/option/Depth Units/value``: ``std_msgs/Float32``, metres per depth unit;
- ``.../Accel_I/imu/data``: ``sensor_msgs/Imu`` of the motion module (D435i, D455), where
  recorded.

Unlike a ROS driver's ``aligned_depth_to_color``, the viewer keeps depth in the depth camera's
frame and size: every depth image is registered to the colour image here
(:func:`~stairloc.inference.geometry.registration.register_depth`, the SDK's align to colour:
the colour camera's frame, its intrinsics and size). Gravity comes from the accelerometer
(averaged over 50 ms around each frame, as for any bag's IMU), turned into the colour frame
by the two streams' extrinsics. A recording has no pose: its frames are localized, not fused.

Frames: the colour camera's optical frame (OpenCV: x right, y down, z forward), metres.
"""

from __future__ import annotations

import logging
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from stairloc.inference.common.errors import InputError
from stairloc.inference.geometry.camera import Intrinsics, realsense_intrinsics
from stairloc.inference.geometry.registration import register_depth
from stairloc.inference.sequence import MAX_DT_S
from stairloc.rosio.bag import BagSequence, BagTopics, open_bag, pose_matrix

log = logging.getLogger(__name__)

#: A stream's topics: /device_D/sensor_S/<Stream>_I/<rest>.
STREAM_TOPIC = re.compile(r"^/device_(\d+)/sensor_(\d+)/([A-Za-z]+)_(\d+)/(.+)$")
#: The oldest layout read here (version 2 and older kept options and extrinsics elsewhere).
MIN_FILE_VERSION = 3


def is_realsense_layout(topics: list[str] | set[str]) -> bool:
    """Whether a bag's topic names are librealsense's recording layout (a depth stream's
    frames under ``/device_D/sensor_S/Depth_I/image/data``)."""
    return any((m := STREAM_TOPIC.match(t)) and m.group(3) == "Depth"
               and m.group(5) == "image/data" for t in topics)


def intrinsics_from_recording(msg: Any) -> Intrinsics:
    """A recording's ``CameraInfo`` (K, D and the SDK's distortion name) as Intrinsics."""
    k = np.asarray(msg.K if hasattr(msg, "K") else msg.k, dtype=np.float64)
    d = [float(c) for c in (msg.D if hasattr(msg, "D") else msg.d)]
    model = str(msg.distortion_model).strip().lower().replace(" ", "_")
    return realsense_intrinsics(k[0], k[4], k[2], k[5], msg.width, msg.height, model, d)


@dataclass(frozen=True)
class Stream:
    """One recorded stream: its topic prefix (``/device_0/sensor_1/Color_0``) and parts."""

    prefix: str
    device: int
    sensor: int
    kind: str


@dataclass(frozen=True)
class RecordingLayout:
    """What a recording holds for localization: the colour and depth streams, their
    intrinsics, the depth camera's pose in the colour camera's frame (colour_T_depth, 4 x 4),
    metres per depth unit, and the accelerometer's topic with its axes in the colour frame."""

    colour: Stream
    depth: Stream
    colour_intrinsics: Intrinsics
    depth_intrinsics: Intrinsics
    colour_T_depth: np.ndarray  # noqa: N815 - (4, 4): depth-frame points into the colour frame
    depth_units: float | None
    accel_topic: str | None
    colour_R_accel: np.ndarray | None  # noqa: N815 - (3, 3): accelerometer axes in colour


def _streams(topics: list[str]) -> dict[str, list[Stream]]:
    by_kind: dict[str, list[Stream]] = {}
    for t in topics:
        m = STREAM_TOPIC.match(t)
        if m and m.group(5) in ("image/data", "imu/data"):
            s = Stream(t[:-len(m.group(5)) - 1], int(m.group(1)), int(m.group(2)), m.group(3))
            by_kind.setdefault(s.kind, []).append(s)
    return {k: sorted(v, key=lambda s: s.prefix) for k, v in by_kind.items()}


def read_layout(reader: Any, path: Path) -> RecordingLayout:
    """The layout of an open recording (``rosbags`` reader); an InputError naming what is
    missing, with the streams it has."""
    by_topic: dict[str, list] = {}
    for c in reader.connections:
        by_topic.setdefault(c.topic, []).append(c)

    def first(topic: str) -> Any | None:
        conns = by_topic.get(topic)
        for conn, _, raw in reader.messages(connections=conns) if conns else ():
            return reader.deserialize(raw, conn.msgtype)
        return None

    version = first("/file_version")
    if version is not None and int(version.data) < MIN_FILE_VERSION:
        raise InputError(f"{path}: a RealSense recording of format version {version.data}: "
                         f"only version {MIN_FILE_VERSION} and later are read (record it again "
                         "with a current RealSense viewer)")
    streams = _streams(list(by_topic))
    have = ", ".join(s.prefix for v in streams.values() for s in v) or "none"
    picked: dict[str, Stream] = {}
    for kind in ("Depth", "Color"):
        found = streams.get(kind, [])
        if not found:
            raise InputError(f"{path}: a RealSense recording without a {kind} stream (it "
                             f"has: {have}); record colour and depth together")
        if len({s.device for s in found}) > 1 or len(found) > 1:
            log.warning("%s: %d %s streams; reading %s", path, len(found), kind, found[0].prefix)
        picked[kind] = found[0]
    depth, colour = picked["Depth"], picked["Color"]
    if depth.device != colour.device:
        raise InputError(f"{path}: its Depth and Color streams are of two devices "
                         f"({depth.prefix}, {colour.prefix})")
    intr = {}
    for kind, s in picked.items():
        info = first(f"{s.prefix}/info/camera_info")
        if info is None:
            raise InputError(f"{path}: no {s.prefix}/info/camera_info (the {kind} stream's "
                             "intrinsics)")
        intr[kind] = intrinsics_from_recording(info)
        if not (intr[kind].fx > 0 and intr[kind].fy > 0 and intr[kind].width > 0
                and intr[kind].height > 0):
            raise InputError(f"{path}: {s.prefix}/info/camera_info has no calibration (fx "
                             f"{intr[kind].fx:g}, fy {intr[kind].fy:g}, {intr[kind].width}x"
                             f"{intr[kind].height}): the recorder could not read the intrinsics")
    ext = {}
    for kind, s in picked.items():
        tfs = sorted(t for t in by_topic if t.startswith(f"{s.prefix}/tf/"))
        if not tfs:
            raise InputError(f"{path}: no {s.prefix}/tf/<group> (the {kind} stream's "
                             "extrinsics)")
        ext[kind] = (tfs[0].rsplit("/", 1)[1], pose_matrix(first(tfs[0])))
    if ext["Depth"][0] != ext["Color"][0]:
        raise InputError(f"{path}: the Depth and Color extrinsics are of two groups "
                         f"({ext['Depth'][0]}, {ext['Color'][0]}): no transform between them")
    colour_T_ref, depth_T_ref = ext["Color"][1], ext["Depth"][1]
    colour_T_depth = colour_T_ref @ np.linalg.inv(depth_T_ref)
    units_msg = first(f"/device_{depth.device}/sensor_{depth.sensor}/option/Depth Units/value")
    units = float(units_msg.data) if units_msg is not None else None
    if units is not None and not (np.isfinite(units) and units > 0):
        raise InputError(f"{path}: depth units {units}: expected a positive number of metres")
    accel_topic, colour_R_accel = None, None
    for s in streams.get("Accel", []):
        tfs = sorted(t for t in by_topic if t.startswith(f"{s.prefix}/tf/"))
        if s.device == colour.device and tfs and tfs[0].rsplit("/", 1)[1] == ext["Color"][0]:
            accel_T_ref = pose_matrix(first(tfs[0]))
            accel_topic = f"{s.prefix}/imu/data"
            colour_R_accel = colour_T_ref[:3, :3] @ accel_T_ref[:3, :3].T
            break
        log.warning("%s: %s has no extrinsics to the colour stream: its gravity is not used",
                    path, s.prefix)
    return RecordingLayout(colour, depth, intr["Color"], intr["Depth"], colour_T_depth, units,
                           accel_topic, colour_R_accel)


class RealSenseBagSequence(BagSequence):
    """The frames of a RealSense recording (module docstring): colour, depth registered to
    it, the colour stream's intrinsics, gravity from the accelerometer where recorded.
    ``depth_scale`` (metres per unit) serves only where the recording does not say."""

    def __init__(self, path: str | Path, depth_scale: float = 0.001,
                 max_dt_s: float = MAX_DT_S) -> None:
        path = Path(path)
        if not path.exists():
            raise InputError(f"{path}: no such bag (a RealSense recording, .bag)")
        reader = open_bag(path)
        try:
            self.layout = read_layout(reader, path)
        finally:
            reader.close()
        lay = self.layout
        if lay.depth_units is None:
            log.warning("%s: no depth units recorded: %g m per unit taken", path, depth_scale)
        topics = BagTopics(rgb=f"{lay.colour.prefix}/image/data",
                           depth=f"{lay.depth.prefix}/image/data", imu=lay.accel_topic)
        super().__init__(path, topics, lay.colour_intrinsics,
                         lay.depth_units if lay.depth_units is not None else depth_scale,
                         max_dt_s)
        if not self._pairs:
            raise InputError(f"{path}: no depth frame has a colour frame within "
                             f"{1000 * max_dt_s:g} ms by their timestamps ({self._span('depth')}, "
                             f"{self._span('colour')}): streams recorded apart, or in clock "
                             "domains of their own")

    def _span(self, which: str) -> str:
        times = self._depth_times if which == "depth" else self._rgb_times
        if not len(times):
            return f"no {which} frame"
        return f"{len(times)} {which} frames at {times[0]:.3f}-{times[-1]:.3f} s"

    def _to_colour(self, depth: np.ndarray) -> np.ndarray:
        """A depth image (the depth camera's frame and size) registered to the colour image."""
        d = self.layout.depth_intrinsics
        if depth.shape != (d.height, d.width):
            raise InputError(f"{self.path}: a depth image of {depth.shape[1]}x{depth.shape[0]} "
                             f"where its camera info says {d.width}x{d.height}")
        return register_depth(depth, d, self.layout.colour_intrinsics, self.layout.colour_T_depth)

    def _camera_R_imu(self, reader: Any, conns: dict[str, list], imu_frame: str) -> np.ndarray:
        """The accelerometer's axes in the colour camera's frame, from the recording's
        extrinsics."""
        return self.layout.colour_R_accel
