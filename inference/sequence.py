"""A folder of RGB-D frames with poses, read frame by frame.

Layout: ``SEQ/intrinsics.yaml``, ``SEQ/rgb/<stem>.png|jpg``, ``SEQ/depth/<stem>.png`` (16-bit,
depth units; colour and depth share a stem), optional ``SEQ/poses.txt`` in the TUM format
(``timestamp tx ty tz qx qy qz qw`` per line: world_T_camera, metres, world z up; ``#``
comments), optional ``SEQ/imu.txt`` (``timestamp qx qy qz qw``: world_R_camera, world z up) for
the gravity of frames without a pose. Frames are taken in stem order; a stem that parses as a
number is its timestamp in seconds, otherwise the n-th frame is the n-th pose line's time. A
frame gets the pose (and the IMU orientation) whose timestamp is nearest within ``max_dt_s``
(TUM's own association rule: 20 ms), else none (it is localized but cannot be fused; with an
IMU orientation, gravity still comes from it).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stairloc.inference.common.errors import InputError
from stairloc.inference.frames import IMAGE_SUFFIXES, read_depth, read_intrinsics, read_rgb
from stairloc.inference.geometry.camera import Intrinsics
from stairloc.inference.geometry.gravity import quaternion_to_matrix

#: TUM's association window (seconds).
MAX_DT_S = 0.02


@dataclass(frozen=True)
class SequenceFrame:
    """One frame of a sequence: its images (RGB uint8, depth metres), time and pose."""

    stem: str
    time_s: float
    rgb: np.ndarray
    depth: np.ndarray
    world_T_camera: np.ndarray | None  # noqa: N815 - (4, 4), metres, world z up; None: none near
    #: The camera's orientation (3, 3), world z up: the pose's, else the IMU's nearest in time.
    world_R_camera: np.ndarray | None = None  # noqa: N815
    #: World z (metres) of the floor the robot stands on, where the sequence knows it (a robot
    #: base's pose, its origin on the floor): the camera height is the camera's z above it, on
    #: whatever floor or landing the robot has climbed to.
    floor_z: float | None = None


def _stamped_rotations(path: Path, fields: str, what: str
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(timestamps (N,), the numbers between stamp and quaternion (N, k), rotations (N, 3, 3))
    of a file with one ``timestamp ... qx qy qz qw`` line per sample (``fields`` names them);
    ``#`` comments; one-line errors naming the file and line (``what``: the samples' name)."""
    width = len(fields.split())
    times, middles, rotations = [], [], []
    for number, line in enumerate(path.read_text().splitlines(), 1):
        text = line.split("#", 1)[0].strip()
        if not text:
            continue
        try:
            v = [float(x) for x in text.split()]
        except ValueError:
            raise InputError(f"{path}: line {number}: expected {width} numbers ({fields}), got "
                             f"{text!r}") from None
        if len(v) != width or not np.all(np.isfinite(v)):
            raise InputError(f"{path}: line {number}: expected {width} finite numbers "
                             f"({fields}), got {len(v)}")
        q = np.asarray(v[-4:])
        if not 0.5 < np.linalg.norm(q) < 2.0:
            raise InputError(f"{path}: line {number}: the quaternion {v[-4:]} is not a rotation")
        if times and v[0] < times[-1]:
            raise InputError(f"{path}: line {number}: time goes backwards ({v[0]} after "
                             f"{times[-1]})")
        times.append(v[0])
        middles.append(v[1:-4])
        rotations.append(quaternion_to_matrix(q / np.linalg.norm(q)))
    if not times:
        raise InputError(f"{path}: no {what}")
    return np.asarray(times), np.asarray(middles).reshape(len(times), -1), np.stack(rotations)


def read_tum_poses(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """(timestamps (N,) seconds, world_T_camera (N, 4, 4)) of a TUM trajectory file
    (``timestamp tx ty tz qx qy qz qw``); one-line errors naming the file and line."""
    times, t, R = _stamped_rotations(Path(path), "timestamp tx ty tz qx qy qz qw", "poses")
    poses = np.tile(np.eye(4), (len(times), 1, 1))
    poses[:, :3, :3], poses[:, :3, 3] = R, t
    return times, poses


def read_imu_orientations(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """(timestamps (N,) seconds, world_R_camera (N, 3, 3)) of an ``imu.txt``
    (``timestamp qx qy qz qw``, world z up); one-line errors naming the file and line."""
    times, _, R = _stamped_rotations(Path(path), "timestamp qx qy qz qw", "orientations")
    return times, R


def _stem_time(stem: str) -> float | None:
    try:
        t = float(stem)
    except ValueError:
        return None
    return t if np.isfinite(t) else None


class FolderSequence:
    """The frames of a sequence folder (see the module docstring), in stem order."""

    def __init__(self, root: str | Path, depth_scale: float = 0.001,
                 max_dt_s: float = MAX_DT_S) -> None:
        self.root = Path(root)
        if not self.root.is_dir():
            raise InputError(f"{self.root}: not a folder (expected SEQ/ with rgb/, depth/ and "
                             "intrinsics.yaml)")
        for need in ("rgb", "depth", "intrinsics.yaml"):
            if not (self.root / need).exists():
                raise InputError(f"{self.root}: no {need} in it (expected rgb/, depth/ and "
                                 "intrinsics.yaml)")
        self.intrinsics: Intrinsics = read_intrinsics(self.root / "intrinsics.yaml")
        self.depth_scale, self.max_dt_s = depth_scale, max_dt_s
        rgb = {p.stem: p for p in (self.root / "rgb").iterdir()
               if p.suffix.lower() in IMAGE_SUFFIXES}
        depth = {p.stem: p for p in (self.root / "depth").iterdir() if p.suffix.lower() == ".png"}
        self.stems = sorted(set(rgb) & set(depth),
                            key=lambda s: (_stem_time(s) is None, _stem_time(s) or 0.0, s))
        if not self.stems:
            raise InputError(f"{self.root}: no frame has both rgb/<stem> and depth/<stem>.png")
        self._rgb, self._depth = rgb, depth
        poses, imu = self.root / "poses.txt", self.root / "imu.txt"
        self.pose_times, self.poses = read_tum_poses(poses) if poses.is_file() else (None, None)
        self.imu_times, self.imu = read_imu_orientations(imu) if imu.is_file() else (None, None)

    def __len__(self) -> int:
        return len(self.stems)

    def _time_and_pose(self, k: int, stem: str) -> tuple[float, np.ndarray | None]:
        t = _stem_time(stem)
        if self.pose_times is None:
            return (float(k) if t is None else t), None
        if t is None:                          # the n-th frame is the n-th pose's time
            if k >= len(self.pose_times):
                return float(k), None
            t = float(self.pose_times[k])
        i = int(np.argmin(np.abs(self.pose_times - t)))
        near = abs(self.pose_times[i] - t) <= self.max_dt_s
        return t, (self.poses[i] if near else None)

    def _orientation(self, t: float, pose: np.ndarray | None) -> np.ndarray | None:
        if pose is not None:
            return pose[:3, :3]
        if self.imu_times is None:
            return None
        i = int(np.argmin(np.abs(self.imu_times - t)))
        return self.imu[i] if abs(self.imu_times[i] - t) <= self.max_dt_s else None

    def __iter__(self) -> Iterator[SequenceFrame]:
        for k, stem in enumerate(self.stems):
            t, pose = self._time_and_pose(k, stem)
            yield SequenceFrame(stem, t, read_rgb(self._rgb[stem]),
                                read_depth(self._depth[stem], self.depth_scale), pose,
                                self._orientation(t, pose))


def camera_pose_from_base(world_T_base: np.ndarray, base_T_camera: np.ndarray,
                          base_height_m: float = 0.0) -> tuple[np.ndarray, float]:
    """The camera's pose world_T_base @ base_T_camera (4 x 4, metres, world z up) and the world
    z of the floor the base stands on: its origin's z less ``base_height_m``."""
    return world_T_base @ base_T_camera, float(world_T_base[2, 3]) - base_height_m


class CameraPosesFromBase:
    """A sequence whose poses are a robot base's (world_T_base, e.g. its odometry) seen as the
    camera's: each frame's pose becomes world_T_base @ ``base_T_camera`` (4 x 4, metres: the
    camera's optical frame in the base frame, as ``localize --extrinsics`` takes it), its
    orientation the pose's, and its ``floor_z`` the base's z less ``base_height_m`` (the base
    origin's height above the floor it stands on: 0 for ROS's base_footprint); frames without a
    pose are left as they are."""

    def __init__(self, seq, base_T_camera: np.ndarray, base_height_m: float = 0.0) -> None:
        self.seq = seq
        self.base_T_camera = np.asarray(base_T_camera, dtype=np.float64).reshape(4, 4)
        self.base_height_m = float(base_height_m)
        self.intrinsics = seq.intrinsics

    def __len__(self) -> int:
        return len(self.seq)

    def __iter__(self):
        for f in self.seq:
            if f.world_T_camera is None:
                yield f
                continue
            T, floor_z = camera_pose_from_base(f.world_T_camera, self.base_T_camera,
                                               self.base_height_m)
            yield dataclasses.replace(f, world_T_camera=T, world_R_camera=T[:3, :3].copy(),
                                      floor_z=floor_z)
