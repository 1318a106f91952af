"""Stair-free things that look like stairs to a line detector or to depth: the hard negatives.

A staircase finder is only as good as what it refuses. Each kind here has parallel horizontal
edges, regular spacing or a single level change, which the cascade's stages each test for:

- ``stripes``: paint on the floor at step spacing (parallel lines, no depth change);
- ``shelf``: boards at a regular height over one another (a rise, but no run);
- ``bench``: a seat and a backrest (two level edges, unlike heights and depths);
- ``kerb``: one long, low level change across the view, a pavement beyond;
- ``single_step``: one step up onto a platform (a doorstep, a stage);
- ``ramp``: an inclined plane (a slope with no treads);
- ``railing``: posts and rails with no steps (parallel horizontal bars).

World frame W (x right, y forward, z up, metres; the camera's floor at z = 0), as in
:mod:`stairloc.data.synth.scene`; every part is ``distractor``.
"""

from __future__ import annotations

import math

import numpy as np

from stairloc.data.synth.raycast import Box, BoxGroup

LOOKALIKE_KINDS = ("stripes", "shelf", "bench", "kerb", "single_step", "ramp", "railing")


def _u(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(rng.uniform(lo, hi))


def _yawed(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def lookalike_groups(kind: str, rng: np.random.Generator, near_y: float, lateral: float,
                     floor_surface: str) -> list[BoxGroup]:
    """The boxes of one look-alike of ``kind``, its front edge ``near_y`` metres ahead and its
    middle ``lateral`` metres to the side, facing the camera within 15 degrees."""
    if kind not in LOOKALIKE_KINDS:
        raise ValueError(f"look-alike kind: expected one of {', '.join(LOOKALIKE_KINDS)}, "
                         f"got {kind!r}")
    R = _yawed(math.radians(_u(rng, -15.0, 15.0)))
    origin = np.array([lateral, near_y, 0.0])
    if kind == "ramp":
        # The slab's own frame is pitched: x across, y up the slope, its top face from the floor.
        slope = math.radians(_u(rng, 4.0, 10.0))
        c, s = math.cos(slope), math.sin(slope)
        R = R @ np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
    boxes = _BUILDERS[kind](rng, floor_surface)
    return [BoxGroup(R, origin, tuple(boxes))]


def _stripes(rng: np.random.Generator, floor_surface: str) -> list[Box]:
    """Painted bands at step spacing, 3 mm proud of the floor (light paint on dark ground)."""
    width, spacing = _u(rng, 1.5, 3.0), _u(rng, 0.25, 0.35)
    band = _u(rng, 0.08, 0.15)
    paint = "plaster" if floor_surface in ("asphalt", "grass", "concrete", "wood") else "metal"
    w2 = width / 2
    return [Box((-w2, i * spacing, 0.0), (w2, i * spacing + band, 0.003), paint, "distractor")
            for i in range(int(rng.integers(4, 9)))]


def _shelf(rng: np.random.Generator, floor_surface: str) -> list[Box]:
    """A shelving unit: side panels and boards every 0.3-0.4 m up to 1.6-2 m."""
    width, depth = _u(rng, 0.8, 1.6), _u(rng, 0.3, 0.4)
    height, gap = _u(rng, 1.6, 2.0), _u(rng, 0.30, 0.40)
    w2, t = width / 2, 0.02
    boxes = [Box((-w2 - t, 0.0, 0.0), (-w2, depth, height), "wood", "distractor"),
             Box((w2, 0.0, 0.0), (w2 + t, depth, height), "wood", "distractor"),
             Box((-w2, depth - t, 0.0), (w2, depth, height), "wood", "distractor")]
    z = 0.08
    while z < height:
        boxes.append(Box((-w2, 0.0, z), (w2, depth, z + t), "wood", "distractor"))
        z += gap
    return boxes


def _bench(rng: np.random.Generator, floor_surface: str) -> list[Box]:
    """A bench: a seat at 0.42-0.48 m on four legs, and a backrest."""
    length, seat = _u(rng, 1.2, 2.0), _u(rng, 0.42, 0.48)
    l2, d = length / 2, 0.4
    surface = str(rng.choice(["wood", "metal"]))
    boxes = [Box((-l2, 0.0, seat - 0.05), (l2, d, seat), surface, "distractor"),
             Box((-l2, d - 0.05, seat + 0.1), (l2, d, seat + 0.45), surface, "distractor")]
    for x in (-l2 + 0.05, l2 - 0.1):
        for y in (0.05, d - 0.1):
            boxes.append(Box((x, y, 0.0), (x + 0.05, y + 0.05, seat - 0.05), "metal",
                             "distractor"))
    return boxes


def _platform(rng: np.random.Generator, width: tuple[float, float],
              height: tuple[float, float], depth: tuple[float, float]) -> list[Box]:
    w2 = _u(rng, *width) / 2
    return [Box((-w2, 0.0, 0.0), (w2, _u(rng, *depth), _u(rng, *height)),
                str(rng.choice(["concrete", "stone"])), "distractor")]


def _kerb(rng: np.random.Generator, floor_surface: str) -> list[Box]:
    """A kerb: the floor rises 0.10-0.15 m along a line across the whole view."""
    return _platform(rng, (8.0, 12.0), (0.10, 0.15), (4.0, 8.0))


def _single_step(rng: np.random.Generator, floor_surface: str) -> list[Box]:
    """One step up onto a platform (0.14-0.20 m, 1-3 m deep): a doorstep, a stage."""
    return _platform(rng, (1.0, 3.0), (0.14, 0.20), (1.0, 3.0))


def _ramp(rng: np.random.Generator, floor_surface: str) -> list[Box]:
    """A slab 1.2-2.5 m wide and 3-5 m long, inclined 4-10 degrees (see
    :func:`lookalike_groups`), rising away from the camera from the floor."""
    width, length = _u(rng, 1.2, 2.5), _u(rng, 3.0, 5.0)
    return [Box((-width / 2, 0.0, -0.2), (width / 2, length, 0.0), "concrete", "distractor")]


def _railing(rng: np.random.Generator, floor_surface: str) -> list[Box]:
    """A guard rail with no steps: posts every 1-1.5 m, a top rail and a mid rail."""
    length = _u(rng, 2.0, 4.0)
    height, spacing = _u(rng, 0.9, 1.1), _u(rng, 1.0, 1.5)
    l2 = length / 2
    boxes = [Box((-l2, -0.025, height - 0.05), (l2, 0.025, height), "metal", "distractor"),
             Box((-l2, -0.015, 0.45), (l2, 0.015, 0.48), "metal", "distractor")]
    x = -l2
    while x <= l2 + 1e-6:
        boxes.append(Box((x - 0.025, -0.025, 0.0), (x + 0.025, 0.025, height), "metal",
                         "distractor"))
        x += spacing
    return boxes


_BUILDERS = {"stripes": _stripes, "shelf": _shelf, "bench": _bench, "kerb": _kerb,
             "single_step": _single_step, "ramp": _ramp, "railing": _railing}
