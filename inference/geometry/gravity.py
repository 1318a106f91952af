"""The gravity-aligned ground frame, from a gravity vector, an IMU quaternion or extrinsics.

Ground frame G, expressed in the camera frame (OpenCV optical: x right, y down, z forward):
``y_G`` = gravity (down), ``x_G`` = camera x made horizontal (right), ``z_G = x_G x y_G``
(horizontal, forward). With the default gravity, camera +y, G is the camera frame itself and
the paper's projection onto the ground is pi(x, y, z) = (x, z). Heights are measured up, i.e.
height = -y_G, in metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stairloc.inference.common.errors import InputError


def _unit(v: np.ndarray, what: str, size: int = 3) -> np.ndarray:
    """``v`` scaled to unit length; an InputError naming ``what`` if it cannot be."""
    v = np.asarray(v, dtype=np.float64).reshape(-1)
    n = float(np.linalg.norm(v)) if v.size == size else 0.0
    if v.size != size or not np.all(np.isfinite(v)) or n < 1e-9:
        raise InputError(f"{what}: expected a finite, non-zero {size}-vector, got {v.tolist()}")
    return v / n


def quaternion_to_matrix(q_xyzw: np.ndarray) -> np.ndarray:
    """Rotation matrix of a unit quaternion (x, y, z, w); the quaternion is normalised first."""
    x, y, z, w = _unit(q_xyzw, "quaternion (x y z w)", 4)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def matrix_to_quaternion(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (x, y, z, w), w >= 0, of a 3x3 rotation matrix."""
    R = np.asarray(R, dtype=np.float64)
    tr = np.trace(R)
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = [(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, 0.25 * s]
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = [0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s, (R[2, 1] - R[1, 2]) / s]
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = [(R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s, (R[0, 2] - R[2, 0]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = [(R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s, (R[1, 0] - R[0, 1]) / s]
    q = np.asarray(q)
    q /= np.linalg.norm(q)
    return -q if q[3] < 0 else q


@dataclass(frozen=True)
class GroundFrame:
    """Gravity-aligned frame G (see module docstring) and the camera's height above the floor.

    ``R`` has the axes of G as its columns, in camera coordinates: p_G = R.T @ p_camera.
    ``camera_height_m`` is the height of the camera centre above the floor under it, or None.
    ``source`` says where gravity came from (:data:`GRAVITY_SOURCES`); ``std_deg`` is its
    1-sigma angle in degrees where known (a scene estimate), else None.
    """

    R: np.ndarray
    camera_height_m: float | None = None
    source: str = "given"
    std_deg: float | None = None

    @property
    def gravity(self) -> np.ndarray:
        """Unit gravity (down) in the camera frame."""
        return self.R[:, 1]

    def to_ground(self, points_cam: np.ndarray) -> np.ndarray:
        """Camera-frame points (N, 3) -> G coordinates (N, 3): x right, y down, z forward."""
        return np.asarray(points_cam, dtype=np.float64).reshape(-1, 3) @ self.R

    def to_camera(self, points_g: np.ndarray) -> np.ndarray:
        """G coordinates (N, 3) -> camera-frame points (N, 3)."""
        return np.asarray(points_g, dtype=np.float64).reshape(-1, 3) @ self.R.T

    def height_above_floor(self, points_cam: np.ndarray) -> np.ndarray | None:
        """Height (metres, up) of camera-frame points above the floor, or None without a height."""
        if self.camera_height_m is None:
            return None
        return self.camera_height_m - self.to_ground(points_cam)[:, 1]


#: Where a frame's gravity came from: a vector given by the user (``--gravity``), an IMU or
#: SLAM orientation, the robot's extrinsics, a sequence's camera pose, the scene's planes
#: (:mod:`stairloc.inference.geometry.scene_gravity`), or nowhere (camera +y assumed).
GRAVITY_SOURCES = ("given", "imu", "extrinsics", "pose", "scene", "assumed")


def ground_frame_from_gravity(gravity_cam: np.ndarray = (0.0, 1.0, 0.0),
                              camera_height_m: float | None = None, source: str = "given",
                              std_deg: float | None = None) -> GroundFrame:
    """G from the gravity direction (any length, pointing down) in the camera frame; ``source``
    and ``std_deg`` as in :class:`GroundFrame`."""
    if source not in GRAVITY_SOURCES:
        raise ValueError(f"gravity source {source!r}: expected one of {GRAVITY_SOURCES}")
    g = _unit(gravity_cam, "gravity")
    x = np.array([1.0, 0.0, 0.0]) - g[0] * g
    if np.linalg.norm(x) < 1e-6:  # camera x vertical (rolled 90 deg): use camera z instead
        z = np.array([0.0, 0.0, 1.0]) - g[2] * g
        z /= np.linalg.norm(z)
        x = np.cross(g, z)
    x /= np.linalg.norm(x)
    z = np.cross(x, g)
    if camera_height_m is not None and not (np.isfinite(camera_height_m) and camera_height_m > 0):
        raise InputError(f"camera height: expected a positive number of metres, "
                         f"got {camera_height_m}")
    return GroundFrame(np.column_stack((x, g, z)), camera_height_m, source, std_deg)


def ground_frame_from_pose(world_R_camera: np.ndarray, world_T_camera: np.ndarray | None = None,
                           floor_z: float | None = None) -> GroundFrame:
    """G from a sequence frame's orientation in a world whose z is up (``world_R_camera``,
    3 x 3: a pose's or an IMU's), source ``pose`` where the full pose ``world_T_camera`` (4 x 4)
    is known, else ``imu``; the camera height from the pose and the floor's world height
    ``floor_z`` where both are given."""
    height, source = None, "imu"
    if world_T_camera is not None:
        source = "pose"
        if floor_z is not None:
            height = float(np.asarray(world_T_camera)[2, 3]) - floor_z
    R = np.asarray(world_R_camera, dtype=np.float64).reshape(3, 3)
    return ground_frame_from_gravity(R.T @ np.array([0.0, 0.0, -1.0]), height, source)


def assumed_ground_frame(camera_height_m: float | None = None) -> GroundFrame:
    """G when nothing gives gravity: camera +y, marked ``assumed`` so that the pipeline looks
    for gravity in the scene (and reports no direction where it finds none it can trust)."""
    return ground_frame_from_gravity((0.0, 1.0, 0.0), camera_height_m, "assumed")


def ground_frame_from_imu(world_q_camera_xyzw: np.ndarray,
                          camera_height_m: float | None = None) -> GroundFrame:
    """G from an IMU/SLAM orientation: world_R_camera as a unit quaternion (x, y, z, w; within
    1e-3 of unit length, normalised), world z pointing up."""
    q = np.asarray(world_q_camera_xyzw, dtype=np.float64).reshape(-1)
    norm = float(np.linalg.norm(q)) if q.size == 4 and np.all(np.isfinite(q)) else 0.0
    if abs(norm - 1.0) > 1e-3:
        raise InputError(f"imu quaternion: expected a unit quaternion x,y,z,w, got {q.tolist()} "
                         f"(length {norm:.4g})")
    R_wc = quaternion_to_matrix(q)
    return ground_frame_from_gravity(R_wc.T @ np.array([0.0, 0.0, -1.0]), camera_height_m,
                                     "imu")


def ground_frame_from_extrinsics(base_T_camera: np.ndarray,
                                 base_height_m: float = 0.0) -> GroundFrame:
    """G from the camera pose in the robot base frame (4x4, metres).

    The base frame is ROS-style: z up and level, its origin ``base_height_m`` above the floor
    (0 for ``base_footprint``). Gravity is base -z; the camera height is base z of the camera.
    """
    T = np.asarray(base_T_camera, dtype=np.float64)
    if T.shape != (4, 4):
        raise InputError(f"extrinsics: expected a 4x4 transform, got shape {T.shape}")
    if not np.all(np.isfinite(T)):
        raise InputError("extrinsics: expected finite numbers, got NaN or infinity")
    if not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0], atol=1e-6):
        raise InputError(f"extrinsics: the bottom row is {T[3].tolist()}, expected 0 0 0 1")
    R = T[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-3) or np.linalg.det(R) < 0:
        raise InputError("extrinsics: the rotation part is not a rotation matrix")
    height = float(T[2, 3]) + base_height_m
    if height <= 0:
        raise InputError(f"extrinsics: the camera is {height:.3f} m above the floor; "
                         "expected a positive height (is the base frame z up?)")
    return ground_frame_from_gravity(R.T @ np.array([0.0, 0.0, -1.0]), height, "extrinsics")


#: Accelerometer readings (m/s^2) this far from 9.81 are no rest reading (the sensor moving).
ACCEL_TOLERANCE = 1.5


def gravity_from_accel(accel_xyz: np.ndarray, sensor_to_camera_R: np.ndarray | None = None
                       ) -> np.ndarray | None:
    """Unit gravity (down) in the camera frame from an accelerometer reading (m/s^2, in the
    sensor's frame) and the rotation from that frame to the camera's (3 x 3; identity when
    None); None when the reading is not at rest (:data:`ACCEL_TOLERANCE`). An accelerometer at
    rest reads the reaction to gravity, pointing up: gravity is its opposite."""
    a = np.asarray(accel_xyz, dtype=np.float64).reshape(3)
    norm = float(np.linalg.norm(a))
    if not np.isfinite(norm) or abs(norm - 9.81) > ACCEL_TOLERANCE:
        return None
    R = np.eye(3) if sensor_to_camera_R is None else np.asarray(sensor_to_camera_R).reshape(3, 3)
    return R @ (-a / norm)


def world_R_from_gravity(down_camera: np.ndarray) -> np.ndarray:
    """A camera orientation world_R_camera (3 x 3) in a z-up world whose -z is ``down_camera``
    (unit gravity, camera frame); its heading is arbitrary, as gravity alone gives none."""
    G = ground_frame_from_gravity(down_camera).R                 # columns: x_G, y_G = g, z_G
    camera_R_world = np.column_stack((G[:, 0], G[:, 2], -G[:, 1]))   # world x, y, z in camera
    return camera_R_world.T

