"""Straight staircases as boxes, with their nosings as exact 3D segments (the ground truth).

World frame W: x right, y forward, z up, metres, the camera's floor at z = 0. The staircase
frame is W yawed by ``yaw_rad`` about z and shifted to ``origin``: its y axis is the run (away
from the camera), its x axis along the nosings, and its origin the middle of the first riser's
top edge for an upward flight, the middle of the brink for a downward one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stairloc.data.synth.raycast import Box, BoxGroup

#: Material ids used by the box builders (the renderer maps them to textures).
FLOOR, TREAD, RISER, WALL, LOWER_FLOOR = 0, 1, 2, 3, 4


@dataclass(frozen=True)
class StairSpec:
    """A straight flight. Metres and radians; ``direction`` is 'up' or 'down'."""

    direction: str = "up"
    rise: float = 0.17
    run: float = 0.28
    width: float = 1.2
    n_steps: int = 6
    origin_xy: tuple[float, float] = (0.0, 2.0)
    yaw_rad: float = 0.0

    def __post_init__(self) -> None:
        if self.direction not in ("up", "down"):
            raise ValueError(f"direction must be 'up' or 'down', not {self.direction!r}")
        for name in ("rise", "run", "width"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        if self.n_steps < 1:
            raise ValueError(f"n_steps must be at least 1, got {self.n_steps}")

    @property
    def R(self) -> np.ndarray:
        """world_R_stair."""
        c, s = np.cos(self.yaw_rad), np.sin(self.yaw_rad)
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    @property
    def origin(self) -> np.ndarray:
        return np.array([self.origin_xy[0], self.origin_xy[1], 0.0])

    def boxes(self, far: float = 30.0) -> list[BoxGroup]:
        """The solid geometry; for 'down', the floor around the stairwell too (no floor plane)."""
        w2, r, t, n = self.width / 2, self.rise, self.run, self.n_steps
        boxes: list[Box] = []
        if self.direction == "up":
            depth_total = n * t + far
            for i in range(1, n + 1):
                y0 = (i - 1) * t
                boxes.append(Box((-w2, y0, 0.0), (w2, depth_total, i * r), RISER))
        else:
            bottom = -n * r - 0.5
            # The floor the camera stands on ends at the brink (y = 0); the stairwell is a trench.
            boxes.append(Box((-far, -far, bottom), (far, 0.0, 0.0), FLOOR))
            boxes.append(Box((-far, 0.0, bottom), (-w2, n * t, 0.0), FLOOR))
            boxes.append(Box((w2, 0.0, bottom), (far, n * t, 0.0), FLOOR))
            for i in range(1, n):
                boxes.append(Box((-w2, (i - 1) * t, bottom), (w2, i * t, -i * r), TREAD))
            boxes.append(Box((-far, (n - 1) * t, bottom), (far, far, -n * r), LOWER_FLOOR))
        return [BoxGroup(self.R, self.origin, tuple(boxes))]

    def nosings_world(self) -> np.ndarray:
        """(M, 2, 3) nosing segments in W, nearest first: the brink first for 'down'."""
        w2, r, t = self.width / 2, self.rise, self.run
        if self.direction == "up":
            local = [((-w2, (i - 1) * t, i * r), (w2, (i - 1) * t, i * r))
                     for i in range(1, self.n_steps + 1)]
        else:
            local = [((-w2, 0.0, 0.0), (w2, 0.0, 0.0))]
            local += [((-w2, i * t, -i * r), (w2, i * t, -i * r))
                      for i in range(1, self.n_steps)]
        pts = np.asarray(local, dtype=np.float64)
        return pts @ self.R.T + self.origin
