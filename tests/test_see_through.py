"""The see-through check: the depth between a flight's nosings lies at or before them.

Two nosings of a staircase and of a shelf are built directly (camera frame: x right, y down,
z forward, metres; a level camera, gravity along +y), with depth images of simple planes, so that
the expected share is known exactly; then the stair-free corridor frames that used to give false
staircases go through the whole pipeline.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stairloc.inference.geometry.camera import Intrinsics
from stairloc.inference.geometry.fitting import fit_line
from stairloc.inference.geometry.gravity import ground_frame_from_gravity
from stairloc.inference.geometry.see_through import see_through_share
from stairloc.inference.geometry.stair import Nosing

INTR = Intrinsics(300.0, 300.0, 160.0, 120.0, 320, 240)
FRAME = ground_frame_from_gravity(np.array([0.0, 1.0, 0.0]), 1.2)
NOSING_DIR = np.array([1.0, 0.0, 0.0])
RUN_AXIS = np.array([0.0, 0.0, 1.0])


def _nosing(y: float, z: float, half_width: float = 0.5) -> Nosing:
    """A level nosing across the view at camera height y (down) and depth z (camera frame)."""
    pts = np.column_stack((np.linspace(-half_width, half_width, 50), np.full(50, y),
                           np.full(50, z)))
    return Nosing.from_points(pts, [0], fit_line(pts), FRAME, RUN_AXIS)


def _plane_depth(z: float) -> np.ndarray:
    """A fronto-parallel wall at depth z (metres) filling the image."""
    return np.full((INTR.height, INTR.width), z, dtype=np.float32)


@settings(max_examples=40, deadline=None)
@given(z=st.floats(1.0, 4.0), gap=st.floats(0.15, 0.4), back=st.floats(0.3, 1.0),
       rise=st.floats(0.12, 0.3))
def test_a_wall_behind_shelf_boards_is_seen_through_and_a_riser_is_not(z, gap, back, rise):
    # Shelf boards: one above the other at the same depth; the shelf's back `back` behind.
    lower, upper = _nosing(0.3, z), _nosing(0.3 - rise, z)
    share, seen = see_through_share([lower, upper], _plane_depth(z + back), INTR, FRAME,
                                    NOSING_DIR, RUN_AXIS, tolerance_m=0.08)
    assert seen > 50
    limit = 0.08 + 3 * 0.0022 * (z + back) ** 2
    assert share == (1.0 if back > limit else 0.0)
    # A staircase: the upper nosing `gap` farther, its riser in the plane through it.
    upper = _nosing(0.3 - rise, z + gap)
    share, seen = see_through_share([lower, upper], _plane_depth(z + gap), INTR, FRAME,
                                    NOSING_DIR, RUN_AXIS, tolerance_m=0.08)
    assert seen > 50 and share == 0.0


def _open_riser_depth(y: float, z: float, run: float, wall_z: float) -> np.ndarray:
    """Depth of an open-riser step seen by the level camera: the lower tread, the plane at
    camera y = ``y`` (down) from depth ``z`` to ``z + run``, and through the opening above it a
    wall at ``wall_z``."""
    v = (np.arange(INTR.height, dtype=np.float64) - INTR.cy) / INTR.fy
    with np.errstate(divide="ignore"):
        hit = np.where(v > 0, y / v, np.inf)                 # depth where each row meets it
    on_tread = (hit >= z) & (hit <= z + run)
    col = np.where(on_tread, hit, wall_z).astype(np.float32)
    return np.repeat(col[:, None], INTR.width, axis=1)


@settings(max_examples=40, deadline=None)
@given(z=st.floats(1.0, 3.5), run=st.floats(0.22, 0.36), rise=st.floats(0.13, 0.2),
       back=st.floats(0.4, 2.0), y=st.floats(0.2, 0.35))
def test_an_open_riser_is_seen_through_only_where_the_flight_allows_it(z, run, rise, back, y):
    # One ascending step with an open riser: between its nosings the camera sees the lower tread
    # and, through the opening under the upper nosing, a wall far behind.
    lower, upper = _nosing(y, z), _nosing(y - rise, z + run)
    depth = _open_riser_depth(y, z, run, z + run + back)
    strict, seen = see_through_share([lower, upper], depth, INTR, FRAME, NOSING_DIR, RUN_AXIS,
                                     tolerance_m=0.08)
    assert seen >= 20 and strict > 0.1                      # refused without the exemption
    through_gap, _ = see_through_share([lower, upper], depth, INTR, FRAME, NOSING_DIR,
                                       RUN_AXIS, 0.08, open_step=(run, rise))
    assert through_gap == 0.0
    # The same pair is no step of a flight with another run or rise: the exemption is not
    # theirs, and a shelf's boards (one above the other, no run) never get it.
    for other in ((2.0 * run, rise), (run, 2.0 * rise), (run, -rise)):
        assert see_through_share([lower, upper], depth, INTR, FRAME, NOSING_DIR, RUN_AXIS,
                                 0.08, open_step=other)[0] == strict
    board = _nosing(y - rise, z)
    shelf, _ = see_through_share([lower, board], _plane_depth(z + back), INTR, FRAME,
                                 NOSING_DIR, RUN_AXIS, 0.08, open_step=(run, rise))
    assert shelf == (1.0 if back > 0.08 + 3 * 0.0022 * (z + back) ** 2 else 0.0)


def test_holes_lines_too_close_and_nosings_side_by_side_give_no_samples():
    lower, upper = _nosing(0.6, 2.0), _nosing(0.4, 2.0)
    holes = np.full((INTR.height, INTR.width), np.nan, dtype=np.float32)
    assert see_through_share([lower, upper], holes, INTR, FRAME, NOSING_DIR, RUN_AXIS,
                             0.08) == (0.0, 0)
    # Less than 3 px apart in the image: nothing between them to read.
    close = _nosing(0.6 - 0.005, 2.0)
    assert see_through_share([lower, close], _plane_depth(3.0), INTR, FRAME, NOSING_DIR,
                             RUN_AXIS, 0.08)[1] == 0
    # Side by side along the nosings (no common extent): not a pair that is checked.
    left = Nosing.from_points(*_shifted(-1.5), FRAME, RUN_AXIS)
    right = Nosing.from_points(*_shifted(1.5), FRAME, RUN_AXIS)
    assert see_through_share([left, right], _plane_depth(3.0), INTR, FRAME, NOSING_DIR,
                             RUN_AXIS, 0.08)[1] == 0


def _shifted(x: float):
    pts = np.column_stack((np.linspace(x - 0.4, x + 0.4, 30), np.full(30, 0.5), np.full(30, 3.0)))
    return pts, [0], fit_line(pts)


@pytest.fixture(scope="module")
def corridor(tmp_path_factory):
    """Corridor seed 1 (analytic depth), rendered once: its frames 5 and 11 show shelf boards
    at 4 m and 3 m that gave false ascending flights before the check."""
    from stairloc.data.synth.sequence import write_sequence
    from stairloc.inference.sequence import FolderSequence

    root = tmp_path_factory.mktemp("corridor") / "seq"
    write_sequence(root, "corridor", 20, seed=1000, variant=1, sensor="analytic")
    return FolderSequence(root)


#: The shelf's region in frames 5 and 11 (a detector's box around it plus the margin), given so
#: that what is tested is the geometry's check, whatever box a detector draws.
_SHELF_ROI = {5: (284, 127, 402, 250), 11: (273, 111, 416, 278)}


@pytest.mark.parametrize("frame_index", [5, 11])
def test_the_corridor_shelf_is_no_staircase_because_its_back_is_seen(corridor, frame_index):
    """With the check off the shelf is still a flight, so the check is what refuses it. (The
    shelf's lowest board lies on the floor, so the floor-edge rule refuses it too: that rule is
    off here, to see this check alone, and on in the default pipeline's last assertion, which
    also takes the detector's own box. The depth is read beside each sample here, as when the
    check was made: with the surface beside each segment, ``depth.surface_band_px``, frame 5's
    shelf has only two nosings a step apart and the step model refuses it first.)"""
    from stairloc.inference.pipeline import Pipeline

    f = list(corridor)[frame_index]
    R, z = f.world_T_camera[:3, :3], float(f.world_T_camera[2, 3])
    gframe = ground_frame_from_gravity(R.T @ np.array([0.0, 0.0, -1.0]), z, "pose")
    pipe = Pipeline.open(precision="int8")
    default = pipe.config
    cfg = dataclasses.replace(default, geometry=dataclasses.replace(
        default.geometry, ascending_floor_fraction=0.0), depth=dataclasses.replace(
        default.depth, surface_band_px=(0, 0)))
    pipe.config = cfg
    roi = _SHELF_ROI[frame_index]
    res = pipe.localize(f.rgb, f.depth, corridor.intrinsics, frame=gframe, roi=roi)
    assert res.estimate is None
    if frame_index == 5:   # (frame 11 goes on to try depth edges; its last reason is theirs)
        assert "lies beyond them" in res.reason
    pipe.config = dataclasses.replace(cfg, geometry=dataclasses.replace(cfg.geometry,
                                                                        max_see_through=1.0))
    off = pipe.localize(f.rgb, f.depth, corridor.intrinsics, frame=gframe, roi=roi)
    assert off.estimate is not None and off.estimate.kind == "steps"
    assert not math.isnan(off.estimate.yaw_deg)
    assert off.extra["diagnostics"]["see_through_pct"] > 10
    pipe.config = default
    assert pipe.localize(f.rgb, f.depth, corridor.intrinsics, frame=gframe).estimate is None
