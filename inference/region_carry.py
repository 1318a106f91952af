"""The last localized flight's region, for the next frames of a sequence whose detector finds
nothing.

In a sequence the detector misses a staircase it found a moment before (far away, small, seen
at an angle, half out of view); the staircase has not gone. A :class:`RegionCarry` keeps the
flight of the last frame that localized one and offers it to the following frames, at most
``max_frames`` of them, as their region of interest where their detector finds no box
(:meth:`~stairloc.inference.pipeline.Pipeline.localize`'s ``carried_roi``). With camera poses
(world_T_camera, 4 x 4, metres) the flight's 3D box moves into the new camera and is projected
there, so a turning or walking robot keeps it in view; without poses the old region's pixels are
used. Either way the region is widened by ``margin`` of its size: the geometry still has to find
the flight in it, with every check it makes on a detector's box.

Points in the camera frame (OpenCV optical: x right, y down, z forward), metres.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from stairloc.inference.geometry.camera import Intrinsics, project
from stairloc.inference.geometry.stair import StairEstimate

#: A flight found in a carried region counts only this close (metres, first step to first
#: step) to the carried one, where poses tell where that one is (the stair nodes' gate).
CARRY_GATE_M = 0.6
#: A lone brink's box: this far beyond it (run, metres) and below it (the drop).
_BRINK_RUN_M = 1.0
_BRINK_DROP_M = 0.5


def flight_corners(estimate: StairEstimate) -> np.ndarray:
    """Corners (8, 3) of a box around the flight, camera frame, metres: across its width, from
    its first nosing (and the floor or drop beside it) to its last."""
    R = np.asarray(estimate.rotation, dtype=np.float64)
    along, down, run_dir = R[:, 0], R[:, 1], R[:, 2]
    first = np.asarray(estimate.first_step_m, dtype=np.float64)
    half = 0.5 * max(float(estimate.width_m), 0.3) * along
    if estimate.rise_m is None or estimate.run_m is None:        # a lone brink
        near, far = first + _BRINK_DROP_M * down, first + _BRINK_RUN_M * run_dir
        far = far + _BRINK_DROP_M * down
        ends = (first, near, far, first + _BRINK_RUN_M * run_dir)
    else:
        up_run = -1.0 if estimate.direction != "down" else 1.0   # heights go up or down the run
        steps = max(int(estimate.n_steps) - 1, 0)
        last = first + steps * (estimate.run_m * run_dir + up_run * estimate.rise_m * down)
        # Each end nosing and the tread or floor a rise below it: the floor before an ascending
        # flight's first riser, the landing after a descending one's last.
        ends = (first, first + estimate.rise_m * down, last, last + estimate.rise_m * down)
    return np.array([e + s * half for e in ends[:2] for s in (-1.0, 1.0)]
                    + [e + s * half for e in ends[2:] for s in (-1.0, 1.0)])


def _widened(x0: float, y0: float, x1: float, y1: float, margin: float, width: int,
             height: int) -> tuple[int, int, int, int] | None:
    dx, dy = margin * (x1 - x0), margin * (y1 - y0)
    box = (max(int(np.floor(x0 - dx)), 0), max(int(np.floor(y0 - dy)), 0),
           min(int(np.ceil(x1 + dx)), width), min(int(np.ceil(y1 + dy)), height))
    return box if box[2] - box[0] >= 8 and box[3] - box[1] >= 8 else None


@dataclass
class _Kept:
    estimate: StairEstimate
    roi: tuple[int, int, int, int]
    world_T_camera: np.ndarray | None   # noqa: N815 - the pose of the frame that found it
    age: int = 0


def region_carry_for(config) -> RegionCarry | None:
    """The carry a sequence runner uses with a
    :class:`~stairloc.inference.config.PipelineConfig` (``detector.carry_frames`` and
    ``carry_margin``), None where it is off."""
    d = config.detector
    return RegionCarry(d.carry_frames, d.carry_margin) if d.carry_frames > 0 else None


def _now_T_then(kept: _Kept, world_T_camera: np.ndarray) -> np.ndarray:
    """This camera from the one that found the kept flight: camera (then) -> world -> camera
    (now), 4 x 4."""
    return np.linalg.inv(np.asarray(world_T_camera, dtype=np.float64)) @ kept.world_T_camera


class RegionCarry:
    """The last localized flight, carried over at most ``max_frames`` frames (see the module
    docstring). Call :meth:`region` before a frame and :meth:`update` with its result."""

    def __init__(self, max_frames: int = 5, margin: float = 0.15) -> None:
        if max_frames < 1:
            raise ValueError(f"max_frames: expected at least 1, got {max_frames}")
        if margin < 0:
            raise ValueError(f"margin: expected a non-negative fraction, got {margin}")
        self.max_frames, self.margin = int(max_frames), float(margin)
        self._kept: _Kept | None = None

    def region(self, intrinsics: Intrinsics, world_T_camera: np.ndarray | None = None
               ) -> tuple[int, int, int, int] | None:
        """(x0, y0, x1, y1) pixels (x1/y1 exclusive) where the kept flight is in this frame, or
        None: nothing kept, kept too long, or the flight out of view. ``world_T_camera``: this
        frame's pose (used where the kept flight's frame had one too)."""
        kept = self._kept
        if kept is None:
            return None
        w, h = intrinsics.width, intrinsics.height
        if kept.world_T_camera is None or world_T_camera is None:
            return _widened(*kept.roi, self.margin, w, h)
        corners = flight_corners(kept.estimate)
        now_T_then = _now_T_then(kept, world_T_camera)
        pts = corners @ now_T_then[:3, :3].T + now_T_then[:3, 3]
        pts = pts[pts[:, 2] > 0.1]
        if len(pts) == 0:
            return None
        px = project(pts, intrinsics)
        px = px[np.all(np.isfinite(px), axis=1)]
        if len(px) == 0:
            return None
        x0, y0 = np.clip(px.min(axis=0), [0, 0], [w, h])
        x1, y1 = np.clip(px.max(axis=0), [0, 0], [w, h])
        return _widened(float(x0), float(y0), float(x1), float(y1), self.margin, w, h)

    def expected_first_step(self, world_T_camera: np.ndarray | None = None
                            ) -> np.ndarray | None:
        """The kept flight's first step (3,) in this frame's camera frame, metres; None
        without a kept flight or without both poses."""
        kept = self._kept
        if kept is None or kept.world_T_camera is None or world_T_camera is None:
            return None
        now_T_then = _now_T_then(kept, world_T_camera)
        return now_T_then[:3, :3] @ np.asarray(kept.estimate.first_step_m) + now_T_then[:3, 3]

    def update(self, result, world_T_camera: np.ndarray | None = None) -> None:
        """Keep ``result``'s flight (a :class:`~stairloc.inference.pipeline.LocalizationResult`)
        where it found one, else count one more frame since the kept one was found."""
        if result.estimate is not None and result.roi is not None:
            pose = None if world_T_camera is None else np.asarray(world_T_camera, np.float64)
            self._kept = _Kept(result.estimate, tuple(result.roi), pose)
        elif self._kept is not None:
            self._kept.age += 1
            if self._kept.age >= self.max_frames:
                self._kept = None


def localize_carried(pipeline, carry: RegionCarry | None, rgb: np.ndarray, depth: np.ndarray,
                     intrinsics: Intrinsics, frame=None,
                     world_T_camera: np.ndarray | None = None):
    """``pipeline.localize`` of one sequence frame with ``carry``'s region for a detector miss
    (None: plain ``localize``), then ``carry`` updated. A flight found in the carried region
    must be the carried one: with poses, its first step within ``CARRY_GATE_M`` of where the
    kept flight's lies in this frame; another one there (the far edge of a stairwell, a shelf)
    is dropped with the reason."""
    if carry is None:
        return pipeline.localize(rgb, depth, intrinsics, frame=frame)
    carried = carry.region(intrinsics, world_T_camera)
    expected = carry.expected_first_step(world_T_camera)
    result = pipeline.localize(rgb, depth, intrinsics, frame=frame, carried_roi=carried)
    if (result.estimate is not None and expected is not None
            and result.detection == {"source": "carried"}):
        off = float(np.linalg.norm(np.asarray(result.estimate.first_step_m) - expected))
        if off > CARRY_GATE_M:
            result = dataclasses.replace(
                result, detected=False, estimate=None, kept=np.zeros(0, dtype=int),
                reason=f"the detector found no staircase, and the flight found in the last "
                       f"one's region lies {off:.2f} m from it (more than {CARRY_GATE_M:g})")
    carry.update(result, world_T_camera)
    return result
