"""Stair nodes as ROS messages, as plain dicts shaped like them (numpy only, no ROS needed).

- :func:`node_pose` -> ``geometry_msgs/PoseWithCovarianceStamped``: position = the node's first
  step; orientation = world_R_stair, the stair frame of ``localize``'s ``quaternion_xyzw``
  (x along the nosings, y along gravity (down), z = x cross y: horizontal, across the nosings
  away from where the flight was seen); covariance 6 x 6 row-major in ROS order (x, y, z,
  rotation about x, y, z), m^2 and rad^2.
- :func:`node_markers` -> ``visualization_msgs/MarkerArray``: per node its nosings (a
  LINE_LIST: each step's nosing, from the first step along the flight by the node's rise and
  run; the first nosing alone for a brink without them) and the flight's box (a CUBE).
- :func:`fill_message` copies such a dict into real message objects (``rclpy``'s, or
  ``rosbags``' typestore classes), so one conversion serves the ROS 2 node and bag writers.

Frames: the world of the poses the nodes were fused in (z up), metres. Stamps are seconds.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np

#: visualization_msgs/Marker types and action used here.
LINE_LIST, CUBE, ADD, DELETEALL = 5, 1, 0, 3
#: Marker colours (r, g, b, a) by the node's direction.
COLOURS = {"up": (0.1, 0.8, 0.2, 1.0), "down": (0.9, 0.3, 0.1, 1.0),
           "ambiguous": (0.9, 0.8, 0.1, 1.0)}
#: Rotation variance about the horizontal axes (rad^2): gravity comes from the poses, which
#: the tracker takes as exact; ROS consumers read a zero variance as "unknown" in places.
LEVEL_VARIANCE_RAD2 = 1e-6


def _stamp(t: float) -> dict:
    sec = math.floor(t)
    return {"sec": int(sec), "nanosec": int(round((t - sec) * 1e9)) % 1_000_000_000}


def _header(frame_id: str, stamp_s: float) -> dict:
    return {"frame_id": frame_id, "stamp": _stamp(stamp_s)}


def _xyz(v: Iterable[float]) -> dict:
    x, y, z = (float(c) for c in v)
    return {"x": x, "y": y, "z": z}


def stair_axes(node: Any) -> np.ndarray:
    """world_R_stair (3 x 3): columns x along the nosings, y = gravity (world -z), z = x cross y
    = the node's ``away_w``."""
    a = np.asarray(node.away_w, dtype=np.float64)
    x = np.array([a[1], -a[0], 0.0])
    y = np.array([0.0, 0.0, -1.0])
    return np.column_stack((x, y, np.cross(x, y)))


def _quaternion(R: np.ndarray) -> dict:
    """A rotation matrix as a unit quaternion dict (x, y, z, w), w >= 0."""
    from stairloc.inference.geometry.gravity import matrix_to_quaternion

    q = matrix_to_quaternion(R)
    return {"x": float(q[0]), "y": float(q[1]), "z": float(q[2]), "w": float(q[3])}


def node_pose(node: Any, frame_id: str, stamp_s: float | None = None) -> dict:
    """One :class:`~stairloc.inference.stair_nodes.StairNode` as a
    PoseWithCovarianceStamped dict (stamp: the node's last update unless given)."""
    cov = np.zeros((6, 6))
    cov[0, 0] = cov[1, 1] = cov[2, 2] = float(node.std_m) ** 2
    cov[3, 3] = cov[4, 4] = LEVEL_VARIANCE_RAD2
    cov[5, 5] = math.radians(max(float(node.yaw_std_deg), 0.0)) ** 2 or LEVEL_VARIANCE_RAD2
    return {"header": _header(frame_id, node.last_seen_s if stamp_s is None else stamp_s),
            "pose": {"pose": {"position": _xyz(node.first_step_w),
                              "orientation": _quaternion(stair_axes(node))},
                     "covariance": cov.reshape(-1).tolist()}}


def nosing_lines(node: Any) -> list[tuple[np.ndarray, np.ndarray]]:
    """The node's nosings as (start, end) world points: step k at the first step plus k runs
    along ``away_w`` and k rises up (ascending) or down (descending); the first alone without a
    rise and run."""
    R = stair_axes(node)
    half = 0.5 * float(node.width_m or 0.0) * R[:, 0]
    first = np.asarray(node.first_step_w, dtype=np.float64)
    steps = int(node.n_steps) if node.rise_m is not None and node.run_m is not None else 1
    sign = -1.0 if node.direction == "down" else 1.0
    out = []
    for k in range(max(steps, 1)):
        centre = first.copy()
        if k:
            centre = centre + k * float(node.run_m) * R[:, 2] + \
                np.array([0.0, 0.0, sign * k * float(node.rise_m)])
        out.append((centre - half, centre + half))
    return out


def node_markers(nodes: Iterable[Any], frame_id: str, stamp_s: float,
                 namespace: str = "stairloc") -> dict:
    """A MarkerArray dict: a DELETEALL first (nodes are replaced as they are refined), then
    per node a LINE_LIST of its nosings (id 2 n) and, with a rise and run, a CUBE around the
    flight (id 2 n + 1)."""
    header = _header(frame_id, stamp_s)
    identity = {"position": _xyz((0, 0, 0)), "orientation": {"x": 0.0, "y": 0.0, "z": 0.0,
                                                             "w": 1.0}}
    markers = [{"header": header, "ns": namespace, "id": 0, "type": LINE_LIST,
                "action": DELETEALL, "pose": identity, "scale": _xyz((0, 0, 0)),
                "color": {"r": 0.0, "g": 0.0, "b": 0.0, "a": 0.0}, "points": []}]
    for node in nodes:
        r, g, b, a = COLOURS.get(node.direction, COLOURS["ambiguous"])
        lines = nosing_lines(node)
        markers.append({"header": header, "ns": namespace, "id": 2 * node.node_id,
                        "type": LINE_LIST, "action": ADD, "pose": identity,
                        "scale": _xyz((0.03, 0.0, 0.0)),
                        "color": {"r": r, "g": g, "b": b, "a": a},
                        "points": [_xyz(p) for pair in lines for p in pair]})
        if node.rise_m is None or node.run_m is None or len(lines) < 2:
            continue
        R = stair_axes(node)
        n, run, rise = len(lines), float(node.run_m), float(node.rise_m)
        # Ascending: risers from a rise below the first nosing to the last, treads to a run
        # past it; descending: from the brink down to a rise below the lowest nosing.
        up = (n / 2 - 1) * rise if node.direction != "down" else -n * rise / 2
        centre = np.asarray(node.first_step_w, dtype=np.float64) + 0.5 * n * run * R[:, 2] \
            + np.array([0.0, 0.0, up])
        length, height = n * run, n * rise
        markers.append({"header": header, "ns": namespace, "id": 2 * node.node_id + 1,
                        "type": CUBE, "action": ADD,
                        "pose": {"position": _xyz(centre), "orientation": _quaternion(R)},
                        "scale": _xyz((float(node.width_m or 0.0), height, length)),
                        "color": {"r": r, "g": g, "b": b, "a": 0.25}, "points": []})
    return {"markers": markers}


def fill_message(msg: Any, data: dict, factories: dict[str, Callable[[], Any]] | None = None
                 ) -> Any:
    """Copy ``data`` (a dict as made here) into the message object ``msg``, field by field:
    nested dicts into the existing sub-messages, lists of dicts into new elements made by
    ``factories[field name]`` (e.g. ``{"markers": Marker, "points": Point}``), other values
    as they are (the covariance as a list). Returns ``msg``."""
    factories = factories or {}
    for key, value in data.items():
        if isinstance(value, dict):
            fill_message(getattr(msg, key), value, factories)
        elif isinstance(value, list) and value and isinstance(value[0], dict):
            if key not in factories:
                raise KeyError(f"fill_message: no factory for the elements of {key!r}")
            setattr(msg, key, [fill_message(factories[key](), v, factories) for v in value])
        else:
            setattr(msg, key, value)
    return msg
