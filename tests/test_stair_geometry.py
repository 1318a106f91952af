"""The stair geometry on depth images built from analytic planes (floor plus step boxes).

The scenes are ray cast exactly (stairloc.data.synth); the truth comes from the scene model. The
image segments given to the geometry are the truly visible parts of the nosings, so that these
tests judge the geometry alone (the line detectors have their own tests).
"""

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from stairloc.data.synth.render import CameraSpec, render
from stairloc.data.synth.staircase import StairSpec
from stairloc.inference.geometry.camera import Intrinsics, project
from stairloc.inference.geometry.depth import DepthSamplingConfig
from stairloc.inference.geometry.fitting import wrap_axial_deg
from stairloc.inference.geometry.gravity import ground_frame_from_gravity
from stairloc.inference.geometry.stair import StairGeometryConfig, estimate_stair

SMALL = Intrinsics(191.0, 191.0, 159.5, 119.5, 320, 240)


def _localize(stair, camera, depth=None, height=True):
    frame = render(stair, camera)
    gframe = ground_frame_from_gravity(frame.gravity_camera,
                                       camera.height_m if height else None)
    d = frame.depth if depth is None else depth(frame.depth)
    res = estimate_stair(np.array(frame.visible_segments), d, frame.intrinsics, gframe)
    return frame, res


def _yaw_truth(stair, camera):
    return wrap_axial_deg(math.degrees(stair.yaw_rad) - camera.yaw_deg)


@pytest.mark.parametrize("stair,camera", [
    (StairSpec("up", origin_xy=(0.0, 2.0)), CameraSpec()),
    (StairSpec("up", origin_xy=(0.6, 3.0), yaw_rad=math.radians(25), rise=0.15, run=0.33),
     CameraSpec()),
    (StairSpec("up", origin_xy=(-0.5, 3.0), yaw_rad=math.radians(-35), n_steps=10),
     CameraSpec(pitch_down_deg=15.0)),
    (StairSpec("up", origin_xy=(0.0, 2.5), rise=0.19, run=0.24), CameraSpec(roll_deg=4.0)),
])
def test_upstairs_known_pose_rise_and_run(stair, camera):
    frame, res = _localize(stair, camera)
    e = res.estimate
    assert e is not None, res.reason
    assert e.direction == "up" and e.kind == "steps"
    assert e.direction_from_height == "up" and e.direction_from_trend == "up"
    assert abs(e.yaw_deg - _yaw_truth(stair, camera)) < 0.3
    assert abs(e.rise_m - stair.rise) < 0.005 and abs(e.run_m - stair.run) < 0.005
    assert abs(e.height_m - stair.rise) < 0.01
    np.testing.assert_allclose(e.first_step_m, frame.nosings_camera[0].mean(axis=0), atol=0.02)
    truth_mean = np.concatenate(frame.visible_points).mean(axis=0)
    np.testing.assert_allclose(e.position_m, truth_mean, atol=0.03)
    assert abs(e.width_m - stair.width) < 0.05
    assert e.n_steps == len(frame.visible_segments)
    q = np.asarray(e.quaternion_xyzw)
    assert abs(np.linalg.norm(q) - 1) < 1e-9
    assert all(v is None or (np.all(np.isfinite(v)) and np.all(np.asarray(v) >= 0))
               for v in e.std.values())
    # The estimate carries its rotation: the quaternion's, a right-handed frame whose y is
    # gravity, whose x runs along the true nosings and whose z points up the flight, away.
    from stairloc.inference.geometry.gravity import quaternion_to_matrix

    R = np.asarray(e.rotation)
    np.testing.assert_allclose(R, quaternion_to_matrix(q), atol=1e-9)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-9)
    assert abs(np.linalg.det(R) - 1) < 1e-9
    g = np.asarray(frame.gravity_camera) / np.linalg.norm(frame.gravity_camera)
    np.testing.assert_allclose(R[:, 1], g, atol=1e-6)
    true_dir = np.diff(frame.nosings_camera[0], axis=0)[0]
    true_dir /= np.linalg.norm(true_dir)
    assert abs(float(e.nosing_direction @ true_dir)) > np.cos(np.radians(0.5))
    rise = np.asarray(frame.nosings_camera[1]).mean(axis=0) - frame.nosings_camera[0].mean(axis=0)
    assert float(e.run_direction @ rise) > 0.8 * stair.run


@pytest.mark.parametrize("distance,pitch", [(2.0, 0.0), (3.0, 0.0), (3.0, 15.0)])
def test_downstairs_brink_seen_from_a_level_or_pitched_camera(distance, pitch):
    stair = StairSpec("down", origin_xy=(0.0, distance))
    camera = CameraSpec(pitch_down_deg=pitch)
    frame, res = _localize(stair, camera)
    e = res.estimate
    assert e is not None, res.reason
    assert e.direction == "down"
    assert abs(e.yaw_deg) < 0.5
    assert abs(e.height_m) < 0.03                       # the brink is the floor's edge
    np.testing.assert_allclose(e.first_step_m, frame.nosings_camera[0].mean(axis=0), atol=0.03)


def test_downstairs_seen_from_close_shows_its_steps():
    stair = StairSpec("down", origin_xy=(0.0, 0.9), rise=0.16, run=0.30)
    camera = CameraSpec(height_m=1.1, pitch_down_deg=35.0)
    _, res = _localize(stair, camera)
    e = res.estimate
    assert e is not None, res.reason
    assert e.direction == "down" and e.kind == "steps"
    assert abs(e.rise_m - 0.16) < 0.005 and abs(e.run_m - 0.30) < 0.005


@pytest.mark.parametrize("pitch", [5.0, 10.0])
def test_downstairs_from_a_metre_with_far_nosings_a_few_pixels_apart(pitch):
    # From 1 m the far nosings of a descending flight lie 1-6 px apart in the image; a depth
    # window reaching past the next one reads that step's tread as its own (a far nosing 26 cm
    # off), and pitched 5 deg the flight is refused as seen through. With each window stopped
    # at the first depth jump (depth.stop_at_jump) it is found exactly.
    stair = StairSpec("down", origin_xy=(0.0, 1.0), n_steps=8)
    frame = render(stair, CameraSpec(pitch_down_deg=pitch))
    gframe = ground_frame_from_gravity(frame.gravity_camera, 0.7)
    segs = np.array(frame.visible_segments)
    res = estimate_stair(segs, frame.depth, frame.intrinsics, gframe,
                         depth_cfg=DepthSamplingConfig(stop_at_jump=True))
    e = res.estimate
    assert e is not None, res.reason
    assert e.direction == "down" and e.kind == "steps"
    assert abs(e.rise_m - stair.rise) < 0.005 and abs(e.run_m - stair.run) < 0.01
    np.testing.assert_allclose(e.first_step_m, frame.nosings_camera[0].mean(axis=0), atol=0.02)
    assert abs(e.yaw_deg) < 0.5
    default = estimate_stair(segs, frame.depth, frame.intrinsics, gframe)
    if pitch == 5.0:
        assert default.estimate is None and "lies beyond them" in default.reason
    else:
        assert default.estimate is not None and default.estimate.kind == "steps"


def _without_height(stair, camera, segments=None, floor_from_depth=True, depth=None):
    """estimate_stair with gravity but no camera height; ``segments``: which of the frame's
    visible nosing segments the lines give (default: all)."""
    frame = render(stair, camera)
    segs = np.array(frame.visible_segments if segments is None else segments(frame))
    gframe = ground_frame_from_gravity(frame.gravity_camera, None)
    d = frame.depth if depth is None else depth(frame.depth)
    cfg = StairGeometryConfig(floor_from_depth=floor_from_depth)
    return frame, estimate_stair(segs, d, frame.intrinsics, gframe, cfg)


def test_direction_from_trend_alone_without_camera_height_or_floor():
    _, res = _without_height(StairSpec("up", origin_xy=(0.0, 2.5)), CameraSpec(),
                             floor_from_depth=False)
    e = res.estimate
    assert e.direction == "up" and e.direction_from_height is None and e.height_m is None


@pytest.mark.parametrize("depth", [None, "noisy"])
def test_the_floor_in_front_stands_in_for_a_missing_camera_height(depth):
    """No camera height: the floor seen in depth in front of the flight gives the first
    nosing's height and the steps hidden below the first nosing the lines found."""
    stair, camera = StairSpec("up", origin_xy=(0.0, 2.5)), CameraSpec()
    damage = None if depth is None else (lambda d: _corrupt(d, seed=5))
    frame, res = _without_height(stair, camera, depth=damage)
    e = res.estimate
    assert e.direction_from_height == "up" and e.direction_from_trend == "up"
    assert abs(e.height_m - stair.rise) < 0.02
    assert abs(res.counts["floor_from_depth_cm"] - 100 * camera.height_m) <= 2
    # The lines miss the two lowest nosings: the floor still counts them.
    frame, found = _without_height(stair, camera, segments=lambda f: f.visible_segments[2:],
                                   depth=damage)
    _, lost = _without_height(stair, camera, segments=lambda f: f.visible_segments[2:],
                              floor_from_depth=False, depth=damage)
    truth = frame.nosings_camera[0].mean(axis=0)
    assert np.linalg.norm(np.subtract(found.estimate.first_step_m, truth)) < 0.03
    assert abs(found.estimate.height_m - stair.rise) < 0.02
    assert np.linalg.norm(np.subtract(lost.estimate.first_step_m, truth)) > 0.3
    assert lost.estimate.height_m is None


def test_a_floor_edge_taken_for_the_first_nosing_goes_without_a_camera_height():
    """A crease on the floor a run in front of the flight, where a step below the first would
    have its nosing, among the segments; no height: the floor in front is level with it, so it
    is left out as with a height."""
    from stairloc.inference.geometry.camera import project

    stair, camera = StairSpec("up", origin_xy=(0.0, 2.5)), CameraSpec()

    def with_foot(f):
        d = f.nosings_camera[0, 1] - f.nosings_camera[0, 0]
        run = np.cross(d, f.gravity_camera)
        run *= np.sign(run[2]) / np.linalg.norm(run)                  # level, away from us
        foot = f.nosings_camera[0] + stair.rise * f.gravity_camera - stair.run * run
        return [project(foot, f.intrinsics).reshape(-1), *f.visible_segments]

    frame, res = _without_height(stair, camera, segments=with_foot)
    _, off = _without_height(stair, camera, segments=with_foot, floor_from_depth=False)
    truth = frame.nosings_camera[0].mean(axis=0)
    assert res.counts.get("floor_nosings") == 1
    assert np.linalg.norm(np.subtract(res.estimate.first_step_m, truth)) < 0.03
    assert np.linalg.norm(np.subtract(off.estimate.first_step_m, truth)) > 0.1


def test_no_floor_in_view_leaves_the_height_unknown():
    """A low camera pitched up, close to the flight: the image ends on the treads (one run
    deep each), no floor is reported and no height made up from a tread."""
    stair = StairSpec("up", origin_xy=(0.0, 1.2), n_steps=8)
    camera = CameraSpec(height_m=0.7, pitch_down_deg=-15.0)
    _, res = _without_height(stair, camera, segments=lambda f: f.visible_segments[1:])
    assert res.estimate is not None, res.reason
    assert "floor_from_depth_cm" not in res.counts and res.estimate.height_m is None


def _corrupt(depth, seed=0):
    """D455-like damage: flying pixels across depth edges, holes, z^2 noise."""
    rng = np.random.default_rng(seed)
    d = depth.astype(np.float64).copy()
    up = np.roll(d, 1, axis=0)
    edge = (np.abs(d - up) > 0.1) & (d > 0) & (up > 0)        # no return does not blend
    t = rng.uniform(0, 1, d.shape)
    d = np.where(edge, t * d + (1 - t) * up, d)              # flying pixels between surfaces
    noise = 0.08 / (382.0 * 0.095) * d**2                      # 0.08 px disparity error
    d = d + rng.normal(0, 1, d.shape) * noise
    d[rng.random(d.shape) < 0.15] = 0.0                       # holes
    return d.astype(np.float32)


@pytest.mark.parametrize("stair", [StairSpec("up", origin_xy=(0.3, 2.5),
                                             yaw_rad=math.radians(12)),
                                   StairSpec("down", origin_xy=(0.0, 2.5))])
def test_flying_pixels_holes_and_noise_do_not_move_the_estimate(stair):
    camera = CameraSpec(pitch_down_deg=10.0)
    _, clean = _localize(stair, camera)
    _, noisy = _localize(stair, camera, depth=_corrupt)
    a, b = clean.estimate, noisy.estimate
    assert a is not None and b is not None, noisy.reason
    assert a.direction == b.direction == stair.direction
    np.testing.assert_allclose(b.first_step_m, a.first_step_m, atol=0.02)
    np.testing.assert_allclose(b.position_m, a.position_m, atol=0.02)
    # Within 1 deg, or 4 of its own reported standard errors (a lone brink is one line).
    assert abs(b.yaw_deg - a.yaw_deg) < max(1.0, 4 * b.std["yaw_deg"])
    if a.rise_m is not None:
        assert abs(b.rise_m - a.rise_m) < 0.01 and abs(b.run_m - a.run_m) < 0.01
    # The reported errors grow with the noise and stay finite.
    assert b.std["first_step_m"][2] > a.std["first_step_m"][2]


def test_flat_floor_edges_are_not_a_staircase():
    # Parallel lines on one level (floor tiles): no rise, no drop behind them.
    frame = render(StairSpec("up", origin_xy=(0.0, 2.0)), CameraSpec())
    gframe = ground_frame_from_gravity(frame.gravity_camera, 0.7)
    floor_only = np.where(frame.depth > 0, frame.depth, 0)
    rows = np.arange(300, 470, 30)
    segs = np.array([[100.0, r, 540.0, r] for r in rows])
    # Replace the depth with a pure floor plane: z = f h / (v - cy).
    v = np.arange(480, dtype=np.float64)[:, None]
    plane = np.where(v > 240, 382.0 * 0.7 / np.maximum(v - 240, 1e-9), 0.0)
    floor_only = np.broadcast_to(plane, frame.depth.shape).astype(np.float32)
    res = estimate_stair(segs, floor_only, frame.intrinsics, gframe)
    assert res.estimate is None
    assert "nosing" in res.reason


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.floats(0.13, 0.20), st.floats(0.23, 0.35), st.floats(1.0, 2.5),
       st.floats(-30, 30), st.floats(1.8, 3.5), st.floats(-0.4, 0.4), st.integers(4, 9))
# Found by hypothesis: far nosings of wide, yawed flights whose fitted extents (the extremes of
# noisy points along the line) ran 2-3 px past their segments, the first step 5-6 cm off.
@example(0.15625, 0.25, 2.5, 15.0, 3.0, 0.0, 9)
@example(0.15625, 0.302734375, 2.03125, 30.0, 3.21875, 0.0, 9)
def test_property_upstairs_pose_and_steps(rise, run, width, yaw_deg, dist, lateral, n):
    stair = StairSpec("up", rise=rise, run=run, width=width, n_steps=n,
                      origin_xy=(lateral, dist), yaw_rad=math.radians(yaw_deg))
    camera = CameraSpec(intrinsics=SMALL, pitch_down_deg=10.0)
    frame, res = _localize(stair, camera)
    e = res.estimate
    assert e is not None, res.reason
    assert e.direction == "up"
    assert abs(e.yaw_deg - yaw_deg) < 1.0
    assert abs(e.rise_m - rise) < 0.01 and abs(e.run_m - run) < 0.01
    np.testing.assert_allclose(e.first_step_m, frame.nosings_camera[0].mean(axis=0), atol=0.05)


def test_lowest_nosings_missed_by_the_lines_are_found_in_depth_down_to_the_floor():
    # The line detector missed the two lowest nosings (against the floor, or behind clutter):
    # with a camera height the flight is completed back to the floor, without one it is not
    # (a step predicted at floor level is no edge, but a floor crease could look like one).
    stair = StairSpec("up", origin_xy=(0.0, 2.0), n_steps=7)
    camera = CameraSpec(pitch_down_deg=10.0)
    frame = render(stair, camera)
    segs = np.array(frame.visible_segments[2:])
    first = frame.nosings_camera[0].mean(axis=0)
    third = frame.nosings_camera[2].mean(axis=0)
    with_height = estimate_stair(segs, frame.depth, frame.intrinsics,
                                 ground_frame_from_gravity(frame.gravity_camera, 0.7)).estimate
    np.testing.assert_allclose(with_height.first_step_m, first, atol=0.02)
    assert with_height.n_steps == len(frame.visible_segments)
    assert abs(with_height.height_m - stair.rise) < 0.01
    # Without a height (and the floor in view not looked for: see the next test), it is not.
    without = estimate_stair(segs, frame.depth, frame.intrinsics,
                             ground_frame_from_gravity(frame.gravity_camera, None),
                             StairGeometryConfig(floor_from_depth=False)).estimate
    np.testing.assert_allclose(without.first_step_m, third, atol=0.02)


def test_lowest_steps_hidden_in_depth_too_are_counted_from_the_height_of_the_first_seen():
    # A crate hides the two lowest nosings from the lines and from depth: with a camera height
    # the third nosing stands three rises above the floor, so the first step is put two runs
    # nearer and two rises lower; without a height, or with one that is no whole number of
    # rises, the first step is the lowest nosing seen.
    stair = StairSpec("up", origin_xy=(0.0, 2.0), n_steps=7)
    camera = CameraSpec(pitch_down_deg=10.0)
    frame = render(stair, camera)
    segs = np.array(frame.visible_segments[2:], dtype=np.float64)
    v_second = int(round(max(frame.visible_segments[1][1], frame.visible_segments[1][3])))
    depth = frame.depth.copy()
    depth[v_second - 6:, :] = 0.0                     # the crate leaves a hole
    first = frame.nosings_camera[0].mean(axis=0)
    third = frame.nosings_camera[2].mean(axis=0)
    e = estimate_stair(segs, depth, frame.intrinsics,
                       ground_frame_from_gravity(frame.gravity_camera, 0.7)).estimate
    assert e is not None
    assert e.hidden_steps == 2
    np.testing.assert_allclose(e.first_step_m, first, atol=0.03)
    assert abs(e.height_m - stair.rise) < 0.01
    assert e.n_steps == len(frame.visible_segments)
    assert max(e.std["first_step_m"]) < 0.05
    for height in (None, 0.7 + 0.5 * stair.rise):
        e = estimate_stair(segs, depth, frame.intrinsics,
                           ground_frame_from_gravity(frame.gravity_camera, height)).estimate
        assert e is not None and e.hidden_steps == 0
        np.testing.assert_allclose(e.first_step_m, third, atol=0.03)


def test_a_completed_nosing_read_on_something_in_front_stays_where_the_steps_put_it():
    # Depth showed the predicted nosing's edge, but along its image segment something nearer
    # (a bush, a crate) fills the pixels: the nosing measured there lies metres off the step
    # model and the predicted points stand; on the flight's own depth it is measured.
    from stairloc.inference.geometry.stair import _measured_nosings
    from stairloc.inference.geometry.steps import StepModel

    gframe = ground_frame_from_gravity((0.0, 1.0, 0.0), 0.7)
    model = StepModel(s0=3.0, h0=-0.5, run_m=0.3, rise_m=0.17, index=np.arange(3),
                      members=np.arange(3), run_se=0.002, rise_se=0.002)
    k = 2
    x = np.linspace(-0.5, 0.5, 64)
    predicted = np.column_stack((x, np.full_like(x, 0.5 - k * 0.17), np.full_like(x, 3.6)))
    run_axis = np.array([0.0, 0.0, 1.0])
    cfg = StairGeometryConfig()
    in_front = np.full((SMALL.height, SMALL.width), 1.5, dtype=np.float32)
    got = _measured_nosings([(k, predicted)], model, in_front, SMALL, gframe, run_axis, cfg,
                            DepthSamplingConfig())[k]
    assert abs(got.s - 3.6) < 0.01 and abs(got.h - (-0.16)) < 0.01
    on_flight = np.full((SMALL.height, SMALL.width), 3.62, dtype=np.float32)
    got = _measured_nosings([(k, predicted)], model, on_flight, SMALL, gframe, run_axis, cfg,
                            DepthSamplingConfig())[k]
    assert abs(got.s - 3.62) < 0.005       # measured, not the prediction


def test_first_step_is_the_middle_of_the_flight_when_its_nosing_is_cut_short():
    # Something in front hides the left 60 % of the lowest nosing's segment (and the depth
    # there); the first step is still the middle of the flight, from the other nosings.
    stair = StairSpec("up", origin_xy=(0.0, 2.5), n_steps=6, width=1.6)
    camera = CameraSpec(pitch_down_deg=10.0)
    frame = render(stair, camera)
    segs = np.array(frame.visible_segments, dtype=np.float64)
    u0, v0, u1, v1 = segs[0]
    lo, hi = sorted((u0, u1))
    cut = lo + 0.6 * (hi - lo)
    segs[0] = [cut, v0, hi, v1]
    depth = frame.depth.copy()
    v_first = int(round(v0))
    depth[v_first - 40:v_first + 40, :int(cut) - 3] = 0.0     # the occluder leaves a hole
    res = estimate_stair(segs, depth, frame.intrinsics,
                         ground_frame_from_gravity(frame.gravity_camera, 0.7))
    e = res.estimate
    assert e is not None, res.reason
    np.testing.assert_allclose(e.first_step_m, frame.nosings_camera[0].mean(axis=0), atol=0.03)


def test_a_lone_brink_with_an_uncertain_yaw_is_not_reported():
    stair = StairSpec("down", origin_xy=(0.0, 3.0))
    frame = render(stair, CameraSpec())
    gframe = ground_frame_from_gravity(frame.gravity_camera, 0.7)
    seg = np.asarray(frame.visible_segments[0], dtype=np.float64)
    mid = 0.5 * (seg[:2] + seg[2:])
    short = np.concatenate([mid - [8.0, 0.0], mid + [8.0, 0.0]])[None]   # 16 px of the brink
    noisy = _corrupt(frame.depth)                                        # a real sensor's noise
    res = estimate_stair(short, noisy, frame.intrinsics, gframe)
    assert res.estimate is None
    assert res.reason.startswith("only a brink, and its yaw is uncertain")
    full = estimate_stair(seg[None], noisy, frame.intrinsics, gframe).estimate
    assert full is not None and full.kind == "brink" and full.std["yaw_deg"] <= 2.0


def _nosing_spanning(x0: float, x1: float, run_m: float, rise_m: float):
    """A level nosing (camera frame, level camera) from x0 to x1 at ``run_m`` ahead and
    ``rise_m`` up, for the overlap rule."""
    from stairloc.inference.geometry.fitting import LineFit
    from stairloc.inference.geometry.stair import Nosing

    centre = np.array([0.5 * (x0 + x1), -rise_m, run_m])
    line = LineFit(centre, np.array([1.0, 0.0, 0.0]), (-0.5 * (x1 - x0), 0.5 * (x1 - x0)),
                   0.001, 50)
    return Nosing(np.array([centre]), [0], line, run_m, rise_m, 0.001, 0.001)


def test_a_flight_half_hidden_by_something_in_front_still_overlaps():
    # A bush hides the middle step's right part and its neighbours' left parts (the benchmark
    # frame that was refused so): neighbours need not overlap one another, but each nosing
    # lies within the flight's widest one. Three edges side by side across the view do not.
    from stairloc.inference.geometry.stair import _overlapping

    gframe = ground_frame_from_gravity((0.0, 1.0, 0.0))
    along = np.array([1.0, 0.0, 0.0])
    hidden = [_nosing_spanning(0.3, 0.9, 2.0, 0.2), _nosing_spanning(-1.5, -1.0, 2.28, 0.4),
              _nosing_spanning(-1.4, 0.1, 2.56, 0.6), _nosing_spanning(-1.5, 0.95, 2.84, 0.8)]
    assert _overlapping(hidden, gframe, along, 0.3)
    apart = [_nosing_spanning(-1.4, -0.9, 2.0, 0.17), _nosing_spanning(-0.25, 0.25, 2.28, 0.34),
             _nosing_spanning(0.9, 1.4, 2.56, 0.51)]
    assert not _overlapping(apart, gframe, along, 0.3)
    # One nosing off to the side of an otherwise overlapping flight: not one staircase.
    stray = hidden[:1] + [_nosing_spanning(1.2, 2.0, 2.28, 0.4)] + hidden[2:]
    assert not _overlapping(stray, gframe, along, 0.3)


def test_step_spaced_edges_that_do_not_overlap_are_not_a_staircase():
    # Three boxes 0.17 m apart in height and 0.28 m in depth, like steps, but side by side
    # across the view instead of over one another: the tops of clutter, not a flight.
    from stairloc.data.synth.raycast import Box, BoxGroup, cast

    camera = CameraSpec(pitch_down_deg=15.0)
    boxes = tuple(Box((x0, 2.0 + 0.28 * i, 0.0), (x0 + 0.5, 2.0 + 0.28 * i + 0.6, 0.17 * (i + 1)),
                      "wood", "distractor")
                  for i, x0 in enumerate((-1.4, -0.25, 0.9)))
    intr = camera.intrinsics
    hits = cast(intr.K, intr.width, intr.height, camera.world_R_camera, camera.position,
                [BoxGroup(np.eye(3), np.zeros(3), boxes)], floor_z=0.0)
    depth = hits.depth.astype(np.float32)
    edges_w = [np.array([[b.lo[0], b.lo[1], b.hi[2]], [b.hi[0], b.lo[1], b.hi[2]]])
               for b in boxes]
    from stairloc.inference.geometry.camera import project

    segs = np.array([project(camera.to_camera(e), intr).reshape(-1) for e in edges_w])
    gframe = ground_frame_from_gravity(camera.gravity_camera, camera.height_m)
    res = estimate_stair(segs, depth, intr, gframe)
    assert res.estimate is None
    assert res.reason.startswith("nosings spaced like steps that do not overlap")
    # The same edges with the check off: a (false) staircase of three steps.
    loose = estimate_stair(segs, depth, intr, gframe,
                           dataclasses.replace(StairGeometryConfig(), min_nosing_overlap=0.0))
    assert loose.estimate is not None and loose.estimate.n_steps == 3


def test_a_frame_memo_gives_the_same_estimate_and_is_reused():
    """The depth fallback and the second parallel hypothesis measure segments again: with the
    frame's memo they get the same lines without measuring them twice."""
    stair, camera = StairSpec("up", origin_xy=(0.3, 2.5), yaw_rad=math.radians(10)), CameraSpec()
    frame = render(stair, camera)
    gframe = ground_frame_from_gravity(frame.gravity_camera, camera.height_m)
    segs = np.array(frame.visible_segments, dtype=np.float64)
    alone = estimate_stair(segs, frame.depth, frame.intrinsics, gframe)
    memo: dict = {}
    first = estimate_stair(segs, frame.depth, frame.intrinsics, gframe, memo=memo)
    assert len(memo) == len(segs)
    # In another order, and with the memo filled: the same staircase.
    again = estimate_stair(segs[::-1], frame.depth, frame.intrinsics, gframe, memo=memo)
    assert alone.estimate == first.estimate
    assert again.estimate is not None
    np.testing.assert_allclose(again.estimate.first_step_m, first.estimate.first_step_m,
                               atol=1e-9)
    assert len(memo) == len(segs)
    # What is in the memo is what is used: a segment marked as not horizontal is dropped.
    memo[segs[0].tobytes()] = "not_horizontal"
    marked = estimate_stair(segs, frame.depth, frame.intrinsics, gframe, memo=memo)
    assert marked.counts["not_horizontal"] == first.counts["not_horizontal"] + 1


def _nosing_at(s: float, h: float):
    """A nosing 1 m wide across the camera's view at run distance s and height h (up, relative
    to the camera; level camera: camera z is the run, -y up)."""
    from stairloc.inference.geometry.fitting import LineFit
    from stairloc.inference.geometry.stair import Nosing

    centre = np.array([0.0, -h, s])
    points = centre + np.linspace(-0.5, 0.5, 20)[:, None] * np.array([1.0, 0.0, 0.0])
    line = LineFit(centre, np.array([1.0, 0.0, 0.0]), (-0.5, 0.5), 0.002, 20)
    return Nosing(points, [], line, s, h, 0.003, 0.003)


INTR_VGA = Intrinsics(380.0, 380.0, 320.0, 240.0, 640, 480)


@pytest.mark.parametrize("fraction", [0.5, 0.0])
def test_a_floor_edge_is_not_an_ascending_flights_first_nosing(fraction):
    from stairloc.inference.geometry.stair import _find_flight

    frame = ground_frame_from_gravity((0.0, 1.0, 0.0), 0.7)       # camera 0.7 m above the floor
    cfg = StairGeometryConfig(ascending_floor_fraction=fraction)
    depth = np.zeros((480, 640), np.float32)
    run_axis = np.array([0.0, 0.0, 1.0])

    def flight(nosings):
        counts = {}
        return _find_flight(nosings, np.zeros((0, 4)), depth, INTR_VGA, frame, run_axis, cfg,
                            DepthSamplingConfig(), counts), counts

    # A flight of three nosings 17 cm apart in height from 17 cm above the floor, and the foot
    # of its first riser on the floor just before it (a floor edge where riser meets floor).
    steps = [_nosing_at(3.0 + 0.28 * k, -0.7 + 0.17 * (k + 1)) for k in range(3)]
    found, counts = flight([_nosing_at(2.72, -0.7)] + steps)
    heights = [round(n.h + 0.7, 2) for n in found.chain]
    if fraction:
        assert heights == [0.17, 0.34, 0.51] and counts["floor_nosings"] == 1
    else:
        assert heights == [0.0, 0.17, 0.34, 0.51]       # the floor edge taken as a nosing
    # Several floor edges close together before the flight (the riser's foot, a crease, a
    # shadow's edge): fitted again without one, the chain takes in the next; none stays.
    floor = [_nosing_at(2.66, -0.7), _nosing_at(2.69, -0.7), _nosing_at(2.64, -0.7)]
    found, counts = flight(floor + steps)
    heights = [round(n.h + 0.7, 2) for n in found.chain]
    if fraction:
        assert heights == [0.17, 0.34, 0.51] and counts["floor_nosings"] == 3
    else:
        assert heights[0] == 0.0
    # A crate's foot on the floor and two of its boards above: no staircase once the foot is
    # not a nosing.
    boards = [_nosing_at(4.63, -0.70), _nosing_at(5.09, -0.56), _nosing_at(5.51, -0.44)]
    found, _ = flight(boards)
    if fraction:
        assert isinstance(found, str) and "only 2 nosing(s)" in found
    else:
        assert len(found.chain) == 3
    # A descending flight's brink lies on the floor: it is no ascending chain and stays.
    down = [_nosing_at(3.0 + 0.28 * k, -0.7 - 0.17 * k) for k in range(3)]
    found, counts = flight(down)
    assert len(found.chain) == 3 and "floor_nosings" not in counts


@pytest.mark.parametrize("x, dist, pitch", [(0.8, 3.0, 0.0), (1.0, 4.0, 0.0), (-0.9, 3.5, 0.0),
                                            (-1.0, 3.0, 15.0), (1.2, 4.5, 10.0)])
def test_nosings_grown_in_depth_stop_at_the_flights_end_between_side_walls(x, dist, pitch):
    # Seen from one side, between its side walls, a flight's far wall is seen at a grazing
    # angle: a surface at the nosing line's depth past the flight's end, but with no tread
    # and riser on either side of it. Nosings grown from short segments stop at the end.
    stair = StairSpec("up", origin_xy=(x, dist), n_steps=6, width=1.2)
    frame = render(stair, CameraSpec(pitch_down_deg=pitch), walls=True)
    segs = np.array(frame.visible_segments, dtype=np.float64)
    mid = 0.5 * (segs[:, :2] + segs[:, 2:])
    short = np.hstack([mid + 0.6 * (segs[:, :2] - mid), mid + 0.6 * (segs[:, 2:] - mid)])
    res = estimate_stair(short, frame.depth, frame.intrinsics,
                         ground_frame_from_gravity(frame.gravity_camera, 0.7))
    e = res.estimate
    assert e is not None, res.reason
    a, b = frame.nosings_camera[0]
    u = (b - a) / np.linalg.norm(b - a)
    centre = float((np.asarray(e.first_step_m) - (a + b) / 2) @ u)
    # The widest nosing's ends, seen along the first: inside the flight's (1 cm).
    assert centre - e.width_m / 2 >= -stair.width / 2 - 0.01
    assert centre + e.width_m / 2 <= stair.width / 2 + 0.01
    np.testing.assert_allclose(e.first_step_m, (a + b) / 2, atol=0.02)


@pytest.mark.parametrize("behind", [True, False])
def test_nosings_grow_on_behind_a_post_but_not_past_a_box_hiding_the_end(behind):
    # A post 0.7 m in front of the flight hides a band of every nosing right of its middle;
    # segments on the nosings' left halves grow past the post to the flight's right end only
    # where growth goes on behind what stands in front (otherwise the flight ends at the
    # post and its first step lies some 25 cm to the left).
    from stairloc.data.synth.raycast import Box

    stair = StairSpec("up", origin_xy=(0.0, 3.0), n_steps=5, width=1.2)
    post = Box((0.05, -0.8, 0.0), (0.2, -0.65, 1.6), "metal", "distractor")
    cfg = StairGeometryConfig(extension_behind_occluders=behind)
    gframe = ground_frame_from_gravity((0.0, 1.0, 0.0), 0.7)

    def first_step(boxes):
        frame = render(stair, CameraSpec(), extra_boxes=boxes)
        a, b = frame.nosings_camera[:, 0], frame.nosings_camera[:, 1]
        ends = np.stack([a, a + 0.4 * (b - a)], axis=1).reshape(-1, 3)
        segs = project(ends, frame.intrinsics).reshape(-1, 4)
        res = estimate_stair(segs, frame.depth, frame.intrinsics, gframe, cfg)
        assert res.estimate is not None, res.reason
        return res.estimate, frame.nosings_camera[0].mean(axis=0)

    e, centre = first_step((post,))
    if behind:
        np.testing.assert_allclose(e.first_step_m, centre, atol=0.02)
        assert e.width_m == pytest.approx(1.2, abs=0.03)
    else:
        assert e.first_step_m[0] - centre[0] < -0.15 and e.width_m < 0.9
    # A box in front hiding the flight's right third: the flight is as wide as its widest
    # nosing is seen up to the box, never grown on past it.
    box = Box((0.1, -0.9, 0.0), (1.2, -0.6, 1.4), "cloth", "distractor")
    frame = render(stair, CameraSpec(), extra_boxes=(box,))
    seen = max(n["visible_fraction"] for n in frame.truth["stair"]["nosings"]) * stair.width
    e, _ = first_step((box,))
    assert seen < 0.85 and seen - 0.05 < e.width_m < seen + 0.02


def test_a_brink_seen_at_a_grazing_angle_grows_from_a_short_segment():
    # 4 m ahead of a camera 1.2 m high, the far side of the brink (the steps below) lies
    # nearly on the near floor's viewing ray: not collinear with the floor only by a few
    # degrees, but far off its line. A segment on the brink's middle 40 % grows to its ends.
    stair = StairSpec("down", origin_xy=(0.0, 4.0), width=1.4)
    frame = render(stair, CameraSpec(height_m=1.2), walls=True)
    seg = np.array(frame.visible_segments, dtype=np.float64)[:1]
    mid = 0.5 * (seg[:, :2] + seg[:, 2:])
    short = np.hstack([mid + 0.4 * (seg[:, :2] - mid), mid + 0.4 * (seg[:, 2:] - mid)])
    res = estimate_stair(short, frame.depth, frame.intrinsics,
                         ground_frame_from_gravity(frame.gravity_camera, 1.2))
    e = res.estimate
    assert e is not None and e.kind == "brink", res.reason
    assert e.width_m > 1.1                        # the segment alone spans 0.56 m
    np.testing.assert_allclose(e.first_step_m, frame.nosings_camera[0].mean(axis=0), atol=0.03)


def test_growth_takes_up_an_edge_behind_an_occluder_only_where_it_shows_again():
    from stairloc.inference.geometry.stair import _seen_again

    before = np.arange(0, 6)
    hidden = np.arange(6, 30)
    # Past the occluder, the steps next to its outline (within 5) do not count; 10 steps that
    # show the edge again do (at least the gap of 8), a lone one or two do not.
    again = np.arange(33, 45)
    np.testing.assert_array_equal(_seen_again(np.concatenate([before, again]), hidden, 8, 5),
                                  np.concatenate([before, np.arange(35, 45)]))
    np.testing.assert_array_equal(_seen_again(np.concatenate([before, [31, 40, 41]]), hidden,
                                              8, 5), before)
    # Nothing hidden: every supporting step stands.
    np.testing.assert_array_equal(_seen_again(again, np.zeros(0, int), 8, 5), again)


def test_a_nosing_from_surface_depth_keeps_its_lines_error():
    # Two pieces of one nosing whose depth came from a fitted surface: their points lie exactly
    # on one line, but each line carries the surface's error as its residual; the nosing made
    # of them must still report it (its s and h errors), not the zero residual of its points.
    from stairloc.inference.geometry import stair as geometry
    from stairloc.inference.geometry.fitting import LineFit

    intr = Intrinsics(382.0, 382.0, 319.5, 239.5, 640, 480)
    gframe = ground_frame_from_gravity(np.array([0.0, 1.0, 0.0]), 0.7)
    lines = []
    for k, (x0, x1) in enumerate(((-0.6, -0.1), (0.1, 0.6))):
        pts = np.column_stack((np.linspace(x0, x1, 80), np.full(80, 0.5), np.full(80, 3.0)))
        fit = LineFit(pts.mean(axis=0), np.array([1.0, 0.0, 0.0]), (x0 - pts[:, 0].mean(),
                      x1 - pts[:, 0].mean()), 0.004, 80)
        lines.append(geometry._SegmentLine(k, pts, fit, 0.0))
    segs = np.array([[*project(ln.points[[0, -1]], intr).reshape(-1)] for ln in lines])
    (nosing,) = geometry._nosings(lines, segs, intr, gframe, np.array([0.0, 0.0, 1.0]),
                                  StairGeometryConfig())
    assert nosing.line.rms == pytest.approx(0.004)
    assert nosing.s_se == pytest.approx(0.004 / np.sqrt(160))
