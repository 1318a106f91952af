"""A ROS TF tree (``/tf`` and ``/tf_static``) and the pose of one frame in another at a time.

A robot's bag seldom holds the camera's pose as one topic: SLAM publishes map -> odom, the base's
odometry odom -> base_link, and the robot description the fixed chain base_link -> camera_link ->
camera_color_optical_frame. :class:`TransformTree` keeps every edge (parent -> child, each
child has one parent, as in tf2), and :meth:`TransformTree.lookup` composes the chain between
two frames at a time: dynamic edges interpolated between the two samples around it (translation
linearly, rotation by slerp, as tf2 does), or the nearest sample within ``max_dt_s`` beyond the
first or last (tf2 refuses to extrapolate at all; a frame between two bursts of odometry is
common in recordings).

Transforms are parent_T_child, 4x4, metres (a point in the child frame, mapped to the parent's).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from stairloc.inference.common.errors import InputError
from stairloc.inference.geometry.gravity import matrix_to_quaternion, quaternion_to_matrix


def frame_name(frame_id: str) -> str:
    """A TF frame id as tf2 compares them: without ROS 1's leading slash."""
    return frame_id.lstrip("/")


def slerp(q0: np.ndarray, q1: np.ndarray, w: float) -> np.ndarray:
    """Unit quaternion (x, y, z, w) a fraction ``w`` of the way from ``q0`` to ``q1`` along the
    shorter arc."""
    q0, q1 = np.asarray(q0, dtype=np.float64), np.asarray(q1, dtype=np.float64)
    dot = float(q0 @ q1)
    if dot < 0.0:
        q1, dot = -q1, -dot
    if dot > 0.9995:                       # nearly the same: linear, then normalised
        q = q0 + w * (q1 - q0)
        return q / np.linalg.norm(q)
    theta = np.arccos(min(dot, 1.0))
    return (np.sin((1.0 - w) * theta) * q0 + np.sin(w * theta) * q1) / np.sin(theta)


@dataclass
class _Edge:
    static: bool
    times: list[float] = field(default_factory=list)
    transforms: list[np.ndarray] = field(default_factory=list)
    _sorted: bool = True

    def add(self, t: float, T: np.ndarray) -> None:
        if self.times and t < self.times[-1]:
            self._sorted = False
        self.times.append(t)
        self.transforms.append(T)

    def forget_before(self, t: float) -> None:
        """Drop the samples older than ``t`` but the last of them (still needed to interpolate
        up to the next one)."""
        if self.static or not self.times:
            return
        if not self._sorted:
            self.at(t, 0.0)             # sorts
        k = int(np.searchsorted(self.times, t)) - 1
        if k > 0:
            del self.times[:k], self.transforms[:k]

    def at(self, t: float, max_dt_s: float) -> np.ndarray | None:
        if self.static:
            return self.transforms[-1]
        if not self._sorted:
            order = np.argsort(self.times, kind="stable")
            self.times = [self.times[i] for i in order]
            self.transforms = [self.transforms[i] for i in order]
            self._sorted = True
        times = self.times
        k = int(np.searchsorted(times, t))
        if k < len(times) and times[k] == t:
            return self.transforms[k]
        if 0 < k < len(times):
            t0, t1 = times[k - 1], times[k]
            w = (t - t0) / (t1 - t0)
            A, B = self.transforms[k - 1], self.transforms[k]
            T = np.eye(4)
            T[:3, :3] = quaternion_to_matrix(slerp(matrix_to_quaternion(A[:3, :3]),
                                                   matrix_to_quaternion(B[:3, :3]), w))
            T[:3, 3] = (1.0 - w) * A[:3, 3] + w * B[:3, 3]
            return T
        nearest = 0 if k == 0 else len(times) - 1
        return self.transforms[nearest] if abs(times[nearest] - t) <= max_dt_s else None


class TransformTree:
    """Every parent -> child edge seen on ``/tf`` (dynamic) and ``/tf_static`` (static)."""

    def __init__(self) -> None:
        self._parent: dict[str, str] = {}
        self._edges: dict[str, _Edge] = {}          # by child

    def add(self, parent: str, child: str, t: float, parent_T_child: np.ndarray,
            static: bool = False) -> None:
        """One transform (4x4, metres) of ``child`` in ``parent`` at time ``t`` (seconds). A
        frame given a second parent is an InputError: a TF tree has one parent per frame."""
        parent, child = frame_name(parent), frame_name(child)
        known = self._parent.get(child)
        if known is not None and known != parent:
            raise InputError(f"TF: frame {child!r} has two parents, {known!r} and {parent!r} "
                             "(a TF tree gives each frame one)")
        self._parent[child] = parent
        edge = self._edges.get(child)
        if edge is None or edge.static != static:
            edge = self._edges[child] = _Edge(static)
        edge.add(float(t), np.asarray(parent_T_child, dtype=np.float64))

    def forget_before(self, t: float) -> None:
        """Drop dynamic samples older than ``t`` (seconds) that no lookup at ``t`` or later
        needs: a live node's tree stays bounded."""
        for edge in self._edges.values():
            edge.forget_before(t)

    def frames(self) -> list[str]:
        """Every frame named, sorted."""
        return sorted(set(self._parent) | set(self._parent.values()))

    def _chain(self, frame: str) -> list[str]:
        """``frame`` and its ancestors up to the root."""
        chain, seen = [frame], {frame}
        while chain[-1] in self._parent:
            nxt = self._parent[chain[-1]]
            if nxt in seen:
                raise InputError(f"TF: the frames {' -> '.join(chain + [nxt])} form a loop")
            chain.append(nxt)
            seen.add(nxt)
        return chain

    def check(self, target: str, source: str) -> None:
        """An InputError naming what is wrong when ``source`` cannot be looked up in
        ``target`` (unknown frames listed, or frames in two unconnected trees)."""
        known = self.frames()
        for role, f in (("world", target), ("camera", source)):
            if frame_name(f) not in known:
                raise InputError(f"TF: no frame {f!r} (the {role} frame) in the bag's /tf and "
                                 f"/tf_static (frames: {', '.join(known) or 'none'})")
        a, b = self._chain(frame_name(target)), self._chain(frame_name(source))
        if a[-1] != b[-1]:
            raise InputError(f"TF: {target!r} (tree of {a[-1]!r}) and {source!r} (tree of "
                             f"{b[-1]!r}) are not connected")

    def lookup(self, target: str, source: str, t: float, max_dt_s: float
               ) -> np.ndarray | None:
        """target_T_source (4x4, metres) at time ``t`` (seconds), or None where an edge of the
        chain has no sample within reach of ``t``. Frames must be connected (:meth:`check`)."""
        target, source = frame_name(target), frame_name(source)
        up_s, up_t = self._chain(source), self._chain(target)
        common = next(f for f in up_s if f in set(up_t))

        def to_ancestor(chain: list[str]) -> np.ndarray | None:
            T = np.eye(4)
            for child in chain[:chain.index(common)]:
                step = self._edges[child].at(t, max_dt_s)
                if step is None:
                    return None
                T = step @ T
            return T

        common_T_source, common_T_target = to_ancestor(up_s), to_ancestor(up_t)
        if common_T_source is None or common_T_target is None:
            return None
        return np.linalg.inv(common_T_target) @ common_T_source

    def pose_and_floor(self, world: str, camera: str, base: str | None, t: float,
                       max_dt_s: float) -> tuple[np.ndarray | None, float | None]:
        """world_T_camera at ``t`` (None where the tree cannot give it) and, with ``base`` (a
        robot base's frame on the floor), the floor's world z there (None without it)."""
        pose = self.lookup(world, camera, t, max_dt_s)
        if pose is None or base is None:
            return pose, None
        world_T_base = self.lookup(world, base, t, max_dt_s)
        return pose, (float(world_T_base[2, 3]) if world_T_base is not None else None)
