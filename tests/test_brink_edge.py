"""A lone brink measured along its whole floor edge in depth (inference/geometry/brink_edge.py).

Analytic depth images of a floor with an opening (a stairwell) at a known distance, yaw and
width (tests/floor_scenes.py). Camera frame: OpenCV optical, metres; yaw in degrees on the
ground, as the stair yaw.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from floor_scenes import INTR, camera_frame, edge_points, floor_depth
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from stairloc.inference.geometry.brink import BrinkProposalConfig
from stairloc.inference.geometry.brink_edge import measure_brink_edge
from stairloc.inference.geometry.camera import project
from stairloc.inference.geometry.fitting import wrap_axial_deg
from stairloc.inference.geometry.stair import estimate_brink

CFG = BrinkProposalConfig()


def _roi_around(frame, edge_m, yaw_deg, width_m, centre_m=0.0, margin=20, intr=INTR):
    """The region a detector would give: the opening's edge in the image, plus a margin."""
    ends = project(edge_points(frame, edge_m, yaw_deg,
                               np.array([centre_m - width_m / 2, centre_m + width_m / 2])), intr)
    x0, y0 = np.floor(ends.min(axis=0)) - margin
    x1, y1 = np.ceil(ends.max(axis=0)) + margin
    return (int(max(0, x0)), int(max(0, y0)), int(min(intr.width, x1)),
            int(min(intr.height, y1)))


def _in_view(frame, edge_m, yaw_deg, width_m, centre_m=0.0) -> bool:
    ends = project(edge_points(frame, edge_m, yaw_deg,
                               np.array([centre_m - width_m / 2, centre_m + width_m / 2])), INTR)
    return bool(np.all(np.isfinite(ends)) and np.all(ends[:, 0] > 5)
                and np.all(ends[:, 0] < INTR.width - 5) and np.all(ends[:, 1] > 30)
                and np.all(ends[:, 1] < INTR.height - 40))


def _metres_per_row(frame, edge_m, yaw_deg) -> float:
    """How far (metres, along the run) one image row moves a point of the edge."""
    a, b = project(np.stack([edge_points(frame, edge_m, yaw_deg, [0.0])[0],
                             edge_points(frame, edge_m + 0.01, yaw_deg, [0.0])[0]]), INTR)
    return 0.01 / abs(float(a[1] - b[1]))


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(height=st.floats(0.5, 1.2), pitch=st.floats(0.0, 20.0), edge=st.floats(1.5, 5.0),
       yaw=st.floats(-25.0, 25.0), width=st.floats(0.8, 2.5), drop=st.floats(0.15, 1.5))
def test_the_brink_of_an_opening_is_measured_along_its_whole_width(height, pitch, edge, yaw,
                                                                   width, drop):
    frame = camera_frame(pitch, height)
    assume(_in_view(frame, edge, yaw, width))
    assume(edge * (height + drop) / height < 9.0)     # the lower floor is within range
    depth = floor_depth(frame, edge, "drop", drop, yaw, width_m=width)
    found = measure_brink_edge(depth, INTR, frame, _roi_around(frame, edge, yaw, width), CFG,
                               0.10)
    assert found is not None
    # Whole pixel rows (no grey image here): the yaw to the angle of one row over the width.
    row = _metres_per_row(frame, edge, yaw)
    assert abs(wrap_axial_deg(math.degrees(found.yaw) - yaw)) < (
        math.degrees(math.atan(2 * row / width)) + 0.2)
    # At each end, columns whose rays leave the opening within edge_beyond_px rows beyond the
    # edge see the floor beside it again, and no drop: a ray's lateral position grows by
    # (position / distance) per metre it goes on, so (beyond + 1) rows lose about
    # (beyond + 1) * row * (width / 2) / edge at each end.
    lost = (CFG.edge_beyond_px + 1) * row * width / edge + 0.03
    assert width - lost <= found.line.length <= width + 0.02
    middle = edge_points(frame, edge, yaw, np.array([0.0]))[0]
    assert np.linalg.norm(found.line.midpoint - middle) < lost / 2 + 2 * row
    # What is seen just beyond the edge is the lower floor, drop_m down or more.
    assert found.drop_m >= 0.9 * drop
    assert found.seen > 0.5


def test_an_edge_with_only_holes_beyond_is_no_brink():
    # A dark riser of an ascending flight gives no depth just as a drop out of range does:
    # the drop must be seen.
    frame = camera_frame(5.0, 0.7)
    depth = floor_depth(frame, 3.0, "void", width_m=1.5)
    assert measure_brink_edge(depth, INTR, frame, _roi_around(frame, 3.0, 0.0, 1.5), CFG,
                              0.10) is None


def test_holes_in_the_floor_are_no_edge():
    frame = camera_frame(5.0, 0.7)
    depth = floor_depth(frame, 6.0, "drop", width_m=1.5)       # the edge beyond the region
    roi = _roi_around(frame, 3.0, 0.0, 1.5)
    rows = np.arange(roi[1], roi[3])
    band = rows[(rows % 9) < 4]                                 # stripes of holes across it
    depth[np.ix_(band, np.arange(roi[0], roi[2]))] = 0.0
    assert measure_brink_edge(depth, INTR, frame, roi, CFG, 0.10) is None


def test_an_object_in_front_of_the_edge_does_not_split_it():
    frame = camera_frame(8.0, 0.7)
    depth = floor_depth(frame, 3.0, "drop", width_m=2.0)
    roi = _roi_around(frame, 3.0, 0.0, 2.0)
    # A box 1 m nearer hides the middle 0.9 m of the edge from the image bottom up.
    hidden = project(edge_points(frame, 3.0, 0.0, np.array([-0.45, 0.45])), INTR)
    u0, u1 = int(hidden[0, 0]), int(hidden[1, 0])
    depth[:, u0:u1] = np.where(depth[:, u0:u1] > 0, 2.0, 0.0)
    found = measure_brink_edge(depth, INTR, frame, roi, CFG, 0.10)
    assert found is not None
    assert 0.9 * 2.0 <= found.line.length <= 2.02              # the ends as above
    assert np.linalg.norm(found.line.midpoint - edge_points(frame, 3.0, 0.0, [0.0])[0]) < 0.08


@pytest.mark.parametrize("cut", [(0.2, 0.0), (0.0, 0.3), (0.25, 0.25)])
def test_an_edge_is_followed_past_a_region_that_cuts_it(cut):
    """A region that leaves out part of the brink (a detector's box, a proposal's) still gives
    the whole edge, its middle where the opening's is; with the walk past the region off, the
    cut ends are lost and the middle moves off by half of what is cut."""
    import dataclasses

    frame = camera_frame(8.0, 0.7)
    width, yaw = 2.0, 6.0
    depth = floor_depth(frame, 3.0, "drop", yaw_deg=yaw, width_m=width)
    left, right = cut
    roi = _roi_around(frame, 3.0, yaw, width * (1 - left - right),
                      centre_m=width * (left - right) / 2, margin=0)
    middle = edge_points(frame, 3.0, yaw, [0.0])[0]
    found = measure_brink_edge(depth, INTR, frame, roi, CFG, 0.10)
    assert found is not None
    assert 0.9 * width <= found.line.length <= width + 0.02
    assert np.linalg.norm(found.line.midpoint - middle) < 0.06
    off = measure_brink_edge(depth, INTR, frame, roi,
                             dataclasses.replace(CFG, edge_past_region=0.0), 0.10)
    assert off is not None and off.line.length < (1 - left - right + 0.05) * width
    shift = np.linalg.norm(off.line.midpoint - middle)
    assert shift > width * abs(left - right) / 2 - 0.06


def test_segments_on_the_edge_extend_it_but_do_not_turn_it():
    frame = camera_frame(8.0, 0.7)
    depth = floor_depth(frame, 4.0, "drop", yaw_deg=12.0, width_m=1.6)
    roi = _roi_around(frame, 4.0, 12.0, 2.4)
    alone = measure_brink_edge(depth, INTR, frame, roi, CFG, 0.10)
    # An image segment along the edge's line running 0.4 m past the opening's right end (as
    # a floor edge the depth shows no drop behind), and one tilted a pixel and a half.
    on = project(edge_points(frame, 4.0, 12.0, np.array([-0.8, 1.2])), INTR).reshape(-1)
    tilted = on + np.array([0.0, 1.5, 0.0, -1.5])
    both = measure_brink_edge(depth, INTR, frame, roi, CFG, 0.10,
                              segments=np.stack([on, tilted]))
    assert alone is not None and both is not None
    assert both.yaw == pytest.approx(alone.yaw, abs=1e-9)
    assert 0.9 * 1.6 <= alone.line.length <= 1.62
    assert both.line.length == pytest.approx(2.0, abs=0.03)   # the segment's right end


def _opening_with_grey(frame, edge, yaw):
    """A 2 m wide opening's depth, its region, and a grey image: a light floor and a darker
    lower floor, the step anti-aliased along the edge's exact image line (each pixel's row
    ``v`` and that line's row ``line_v`` in its column are returned too)."""
    depth = floor_depth(frame, edge, "drop", drop_m=0.4, yaw_deg=yaw, width_m=2.0)
    roi = _roi_around(frame, edge, yaw, 2.0)
    ends = project(edge_points(frame, edge, yaw, np.array([-3.0, 3.0])), INTR)
    slope = (ends[1, 1] - ends[0, 1]) / (ends[1, 0] - ends[0, 0])
    v, u = np.mgrid[0:INTR.height, 0:INTR.width].astype(np.float64)
    line_v = ends[0, 1] + (u - ends[0, 0]) * slope
    gray = (60 + 120 * np.clip(v - line_v + 0.5, 0, 1)).astype(np.uint8)
    return depth, roi, gray, v, line_v


def test_the_grey_image_places_the_edge_between_pixel_rows():
    frame = camera_frame(6.0, 0.7)
    edge, yaw = 5.0, 7.0
    depth, roi, gray, _, _ = _opening_with_grey(frame, edge, yaw)
    coarse = measure_brink_edge(depth, INTR, frame, roi, CFG, 0.10)
    fine = measure_brink_edge(depth, INTR, frame, roi, CFG, 0.10, gray=gray)
    err = [abs(wrap_axial_deg(math.degrees(e.yaw) - yaw)) for e in (coarse, fine)]
    assert err[1] < 0.3 and err[1] <= err[0]


def test_holes_along_the_edge_do_not_move_it():
    """A sensor (or the depth model) drops the floor's pixels next to a discontinuity: the
    floor then ends a few rows short of the edge, by a different number of rows in each
    column. The grey image still shows the edge, and the search for it spans the holes."""
    frame = camera_frame(6.0, 0.7)
    edge, yaw = 5.0, 7.0
    depth, roi, gray, v, line_v = _opening_with_grey(frame, edge, yaw)
    holes = np.random.default_rng(3).integers(0, 6, INTR.width)[None, :]   # rows per column
    depth[(v > line_v) & (v < line_v + holes)] = 0.0
    found = measure_brink_edge(depth, INTR, frame, roi, CFG, 0.10, gray=gray)
    assert found is not None
    assert abs(wrap_axial_deg(math.degrees(found.yaw) - yaw)) < 0.3
    # The edge's points lie on the true edge, not up to five rows (~0.5 m) short of it.
    assert np.median(frame.to_ground(found.points) @ np.array([-math.sin(math.radians(yaw)),
                                                              0.0, math.cos(
                                                                  math.radians(yaw))])) \
        == pytest.approx(edge, abs=0.03)


def test_a_few_columns_that_latch_onto_another_edge_do_not_turn_the_brink():
    """Every seventh column shows a darker mark on the floor two rows before the edge, a
    stronger change of brightness than the edge itself: its refined row is 2 px off, and is
    left out of the line (its yaw and the yaw's error)."""
    frame = camera_frame(6.0, 0.7)
    edge, yaw = 5.0, 7.0
    depth, roi, gray, v, line_v = _opening_with_grey(frame, edge, yaw)
    clean = measure_brink_edge(depth, INTR, frame, roi, CFG, 0.10, gray=gray)
    marked = gray.copy()
    columns = (np.arange(INTR.width) % 7 == 0)[None, :]
    marked[columns & (v >= np.floor(line_v) + 2) & (v < np.floor(line_v) + 3)] = 0
    found = measure_brink_edge(depth, INTR, frame, roi, CFG, 0.10, gray=marked)
    assert clean is not None and found is not None
    assert abs(wrap_axial_deg(math.degrees(found.yaw) - yaw)) < 0.3
    assert found.yaw_se <= 1.5 * clean.yaw_se


def test_a_lone_brink_estimate_from_depth():
    frame = camera_frame(4.0, 0.8)
    depth = floor_depth(frame, 3.5, "drop", drop_m=0.6, yaw_deg=-10.0, width_m=1.4,
                        centre_m=0.3)
    roi = _roi_around(frame, 3.5, -10.0, 1.4, centre_m=0.3)
    edge = measure_brink_edge(depth, INTR, frame, roi, CFG, 0.10)
    res = estimate_brink(edge, depth, INTR, frame)
    e = res.estimate
    assert e is not None and e.kind == "brink" and e.direction == "down"
    assert e.yaw_deg == pytest.approx(-10.0, abs=0.5)
    assert np.linalg.norm(np.subtract(e.first_step_m,
                                      edge_points(frame, 3.5, -10.0, [0.3])[0])) < 0.05
    assert e.height_m == pytest.approx(0.0, abs=1e-6)
    assert e.width_m == pytest.approx(1.4, abs=0.1)
    # A shallower drop than a brink needs, or a yaw less certain than a lone brink needs.
    from dataclasses import replace

    from stairloc.inference.geometry.stair import StairGeometryConfig

    shallow = estimate_brink(replace(edge, drop_m=0.05), depth, INTR, frame)
    assert shallow.estimate is None and "drop" in shallow.reason
    vague = estimate_brink(replace(edge, yaw_se=math.radians(3.0)), depth, INTR, frame,
                           StairGeometryConfig(brink_max_yaw_std_deg=2.0))
    assert vague.estimate is None and "yaw is uncertain" in vague.reason


def test_the_pipeline_measures_a_lone_brink_in_depth_where_no_line_shows_it():
    pytest.importorskip("onnxruntime")
    from stairloc.inference.pipeline import Pipeline

    frame = camera_frame(6.0, 0.7)
    depth = floor_depth(frame, 4.0, "drop", drop_m=0.5, yaw_deg=8.0, width_m=1.8)
    roi = _roi_around(frame, 4.0, 8.0, 1.8)
    rgb = np.full((INTR.height, INTR.width, 3), 128, np.uint8)    # no line anywhere
    pipe = Pipeline.from_files()
    res = pipe.localize(rgb, depth, INTR, frame=frame, roi=roi)
    assert res.detected and res.estimate.kind == "brink" and res.estimate.direction == "down"
    assert res.extra["diagnostics"]["brink_columns"] > 50
    assert res.estimate.yaw_deg == pytest.approx(8.0, abs=1.0)
    truth = edge_points(frame, 4.0, 8.0, [0.0])[0]
    assert np.linalg.norm(np.subtract(res.estimate.first_step_m, truth)) < 0.1
    from dataclasses import replace

    pipe.config = replace(pipe.config, brink=replace(pipe.config.brink, edge_from_depth=False))
    off = pipe.localize(rgb, depth, INTR, frame=frame, roi=roi)
    assert not off.detected


@pytest.mark.parametrize("size", [(512, 424), (848, 480), (1280, 720)])
def test_other_sensor_sizes_need_no_tuning(size):
    # The same scene through cameras of other sizes and fields (Kinect v2 depth, D4xx 848 and
    # 1280 wide): the same brink, its yaw to a degree and its middle to a few cm.
    from stairloc.inference.geometry.camera import Intrinsics

    w, h = size
    f = 0.6 * w                                      # about a 80 deg horizontal field
    intr = Intrinsics(f, f, (w - 1) / 2, (h - 1) / 2, w, h)
    frame = camera_frame(8.0, 0.75)
    depth = floor_depth(frame, 3.0, "drop", drop_m=0.5, yaw_deg=10.0, width_m=1.6, intr=intr)
    roi = _roi_around(frame, 3.0, 10.0, 1.6, margin=int(20 * w / 640), intr=intr)
    found = measure_brink_edge(depth, intr, frame, roi, CFG, 0.10)
    assert found is not None
    assert abs(wrap_axial_deg(math.degrees(found.yaw) - 10.0)) < 1.0
    middle = edge_points(frame, 3.0, 10.0, np.array([0.0]))[0]
    assert np.linalg.norm(found.line.midpoint - middle) < 0.1
    assert 0.8 * 1.6 < found.line.length <= 1.62


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(edge=st.floats(2.0, 4.5), yaw=st.floats(-15.0, 15.0), centre=st.sampled_from([-1.0, 1.0]))
def test_a_stairwells_side_wall_beyond_the_edge_does_not_shorten_it(edge, yaw, centre):
    # Seen from one side, the rays past the brink near the opening's far end meet its side
    # wall a little below the floor, not a drop: those columns extend the edge all the same,
    # to the whole width within what the open opening's ends lose (the first test's bound).
    frame = camera_frame(8.0, 0.7)
    width = 1.6
    assume(_in_view(frame, edge, yaw, width, centre))
    walled = floor_depth(frame, edge, "drop", 0.6, yaw, width_m=width, centre_m=centre,
                         side_walls=True)
    pit = floor_depth(frame, edge, "drop", 0.6, yaw, width_m=width, centre_m=centre)
    assert (walled != pit).sum() > 200                         # the wall is in view
    found = measure_brink_edge(walled, INTR, frame, _roi_around(frame, edge, yaw, width, centre),
                               CFG, 0.10)
    assert found is not None
    row = _metres_per_row(frame, edge, yaw)
    lost = (CFG.edge_beyond_px + 1) * row * width / edge + 0.03
    # Besides: a ray that crosses the edge d from the side wall meets the wall d * height /
    # |along| below its top (|along|: how far beside the camera that end is), and within
    # floor_tolerance_m of the top the wall looks like floor.
    lost_wall = CFG.floor_tolerance_m * (abs(centre) + width / 2) / 0.7
    assert width - lost - lost_wall <= found.line.length <= width + 0.02
    assert abs(wrap_axial_deg(math.degrees(found.yaw) - yaw)) < (
        math.degrees(math.atan(2 * row / width)) + 0.2)       # whole pixel rows, as above
    middle = edge_points(frame, edge, yaw, np.array([centre]))[0]
    assert np.linalg.norm(found.line.midpoint - middle) < (lost + lost_wall) / 2 + 2 * row


def test_a_band_wider_than_the_edge_counts_its_columns_against_the_expected_span():
    # A band around a brink the lines gave spans the whole region's width, so that depth may
    # carry the edge past the lines' ends; the edge's columns are a share of its expected span
    # (the lines' extent), not of the band: a narrow opening is still found.
    frame = camera_frame(8.0, 0.7)
    depth = floor_depth(frame, 3.0, "drop", 0.5, 0.0, width_m=0.9)
    tight = _roi_around(frame, 3.0, 0.0, 0.9)
    band = (0, tight[1], INTR.width, tight[3])
    assert measure_brink_edge(depth, INTR, frame, band, CFG, 0.10) is None
    found = measure_brink_edge(depth, INTR, frame, band, CFG, 0.10,
                               span_px=tight[2] - tight[0])
    alone = measure_brink_edge(depth, INTR, frame, tight, CFG, 0.10)
    assert found is not None and alone is not None
    assert found.line.length == pytest.approx(alone.line.length, abs=0.03)
    assert np.linalg.norm(found.line.midpoint - alone.line.midpoint) < 0.02
