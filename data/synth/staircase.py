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


@dataclass(frozen=True)
class StairSpec:
    """A straight flight. Metres and radians; ``direction`` is 'up' or 'down'.

    ``landing`` is the depth of the top platform (up) or of the floor at the foot (down);
    ``lip`` how far each tread's nosing overhangs the riser below it.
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
