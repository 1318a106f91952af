"""Straight staircases as boxes, with their nosings as exact 3D segments (the ground truth).

World frame W: x right, y forward, z up, metres, the camera's floor at z = 0. The staircase
frame is W yawed by ``yaw_rad`` about z and shifted to ``origin_xy``: its y axis is the run (away
from the camera), its x axis along the nosings, and its origin the foot of the first riser for
an upward flight, the brink's riser top for a downward one (the nosing itself sits ``lip`` in
front of it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stairloc.data.synth.raycast import Box, BoxGroup

LIP_THICKNESS_M = 0.03
#: An open-riser flight's treads are slabs this thick, carried by a stringer on each side.
OPEN_TREAD_THICKNESS_M = 0.04
STRINGER_WIDTH_M = 0.05
STRINGER_DEPTH_M = 0.25


@dataclass(frozen=True)
class StairSpec:
    """A straight flight. Metres and radians; ``direction`` is 'up' or 'down'.

    ``landing`` is the depth of the top platform (up) or of the floor at the foot (down);
    ``lip`` how far each tread's nosing overhangs the riser below it. ``open_risers``: no
    risers, each tread a slab on two stringers, so the camera sees between the treads what lies
    under and behind the flight (steel and timber stairs; the landing stays solid).
    """

    direction: str = "up"
    rise: float = 0.17
    run: float = 0.28
    width: float = 1.2
    n_steps: int = 6
    origin_xy: tuple[float, float] = (0.0, 2.0)
    yaw_rad: float = 0.0
    lip: float = 0.0
    landing: float = 1.2
    tread_surface: str = "concrete"
    riser_surface: str = "concrete"
    floor_surface: str = "tiles"
    open_risers: bool = False

    def __post_init__(self) -> None:
        if self.direction not in ("up", "down"):
            raise ValueError(f"direction must be 'up' or 'down', not {self.direction!r}")
        for name in ("rise", "run", "width", "landing"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        if self.n_steps < 1:
            raise ValueError(f"n_steps must be at least 1, got {self.n_steps}")
        if not 0 <= self.lip < self.run / 2:
            raise ValueError(f"lip must be in [0, run/2), got {self.lip}")

    @property
    def R(self) -> np.ndarray:
        """world_R_stair."""
        c, s = np.cos(self.yaw_rad), np.sin(self.yaw_rad)
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    @property
    def origin(self) -> np.ndarray:
        return np.array([self.origin_xy[0], self.origin_xy[1], 0.0])

    @property
    def length(self) -> float:
        """Horizontal extent of the flight from the first riser to the last, metres."""
        return (self.n_steps - 1) * self.run

    def frame_group(self, boxes: list[Box]) -> BoxGroup:
        """Boxes given in the staircase frame as a group."""
        return BoxGroup(self.R, self.origin, tuple(boxes))

    def boxes(self, far: float = 30.0) -> list[Box]:
        """The flight's solid geometry in the staircase frame; for 'down', also the floor around
        the stairwell (the stairwell is cut into it) and the lower floor."""
        w2, r, t, n, lip = self.width / 2, self.rise, self.run, self.n_steps, self.lip
        tread, riser, floor = self.tread_surface, self.riser_surface, self.floor_surface
        if self.open_risers:
            return self._open_boxes(far)
        boxes: list[Box] = []
        if self.direction == "up":
            end = self.length + self.landing
            for i in range(1, n + 1):
                y0 = (i - 1) * t
                top = i * r - (LIP_THICKNESS_M if lip else 0.0)
                boxes.append(Box((-w2, y0, 0.0), (w2, end, top), riser, "stair"))
                if lip:
                    boxes.append(Box((-w2, y0 - lip, top), (w2, end, i * r), tread, "stair"))
        else:
            bottom = -n * r - 0.5
            lower = (n - 1) * t + t           # the foot of the last riser
            boxes.append(Box((-far, -far, bottom), (far, 0.0, 0.0), floor, "floor"))
            boxes.append(Box((-far, 0.0, bottom), (-w2, lower, 0.0), floor, "floor"))
            boxes.append(Box((w2, 0.0, bottom), (far, lower, 0.0), floor, "floor"))
            if lip:
                boxes.append(Box((-w2, 0.0, -LIP_THICKNESS_M), (w2, lip, 0.0), floor, "stair"))
            for i in range(1, n):
                boxes.append(Box((-w2, (i - 1) * t, bottom), (w2, i * t, -i * r), tread, "stair"))
                if lip:
                    boxes.append(Box((-w2, i * t, -i * r - LIP_THICKNESS_M),
                                     (w2, i * t + lip, -i * r), tread, "stair"))
            boxes.append(Box((-far, lower - t, bottom), (far, lower + self.landing + far, -n * r),
                             floor, "lower_floor"))
        return boxes

    def _open_boxes(self, far: float) -> list[Box]:
        """An open-riser flight: tread slabs (the nosing at each slab's front top edge) with a
        sawtooth stringer on each side; the top landing (up) or the floor around the stairwell
        and the lower floor (down) as in :meth:`boxes`."""
        w2, r, t, n, lip = self.width / 2, self.rise, self.run, self.n_steps, self.lip
        tread, floor = self.tread_surface, self.floor_surface
        slab, sw, sd = OPEN_TREAD_THICKNESS_M, STRINGER_WIDTH_M, STRINGER_DEPTH_M
        boxes: list[Box] = []

        def step(front: float, back: float, top: float, bottom_limit: float) -> None:
            boxes.append(Box((-w2, front, top - slab), (w2, back, top), tread, "stair"))
            low = max(top - sd, bottom_limit)
            for x0 in (-w2 - sw, w2):
                boxes.append(Box((x0, front, low), (x0 + sw, back, top), tread, "stair"))

        if self.direction == "up":
            for i in range(1, n):
                step((i - 1) * t - lip, i * t, i * r, 0.0)
            # The top step is the landing's edge: solid, as a floor slab would be.
            boxes.append(Box((-w2, (n - 1) * t - lip, 0.0), (w2, self.length + self.landing,
                                                             n * r), tread, "stair"))
        else:
            bottom = -n * r - 0.5
            lower = (n - 1) * t + t
            boxes.append(Box((-far, -far, bottom), (far, 0.0, 0.0), floor, "floor"))
            boxes.append(Box((-far, 0.0, bottom), (-w2 - sw, lower, 0.0), floor, "floor"))
            boxes.append(Box((w2 + sw, 0.0, bottom), (far, lower, 0.0), floor, "floor"))
            if lip:
                boxes.append(Box((-w2, 0.0, -LIP_THICKNESS_M), (w2, lip, 0.0), floor, "stair"))
            for i in range(1, n):
                # Going down, a tread's nosing is its far edge.
                step((i - 1) * t, i * t + lip, -i * r, -n * r)
            boxes.append(Box((-far, lower - t, bottom), (far, lower + self.landing + far, -n * r),
                             floor, "lower_floor"))
        return boxes

    def side_walls(self, surface: str) -> list[Box]:
        """A wall along each side of the flight, in the staircase frame: up the flight and
        along its landing (1.5 m above it), or down the stairwell."""
        w2, n, r = self.width / 2, self.n_steps, self.rise
        if self.direction == "up":
            top = n * r + 1.5
            end = self.length + self.landing
            return [Box((-w2 - 0.15, -0.3, 0.0), (-w2, end, top), surface, "wall"),
                    Box((w2, -0.3, 0.0), (w2 + 0.15, end, top), surface, "wall")]
        lower = -n * r
        return [Box((-w2 - 0.15, 0.0, lower), (-w2, n * self.run, 0.0), surface, "wall"),
                Box((w2, 0.0, lower), (w2 + 0.15, n * self.run, 0.0), surface, "wall")]

    def nosings_local(self) -> np.ndarray:
        """(M, 2, 3) nosing segments in the staircase frame, nearest first (the brink first for
        'down'), each from -x to +x."""
        w2, r, t, lip = self.width / 2, self.rise, self.run, self.lip
        if self.direction == "up":
            local = [((-w2, (i - 1) * t - lip, i * r), (w2, (i - 1) * t - lip, i * r))
                     for i in range(1, self.n_steps + 1)]
        else:
            local = [((-w2, i * t + lip, -i * r), (w2, i * t + lip, -i * r))
                     for i in range(0, self.n_steps)]
        return np.asarray(local, dtype=np.float64)

    def nosings_world(self) -> np.ndarray:
        """(M, 2, 3) nosing segments in W, nearest first."""
        return self.nosings_local() @ self.R.T + self.origin
