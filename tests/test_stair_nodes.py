"""Stair nodes: estimates from a moving camera fuse into one node per flight, in the world
frame, confirmed only after several frames; transforms checked against exact truth."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stairloc.inference.geometry.fitting import wrap_axial_deg
from stairloc.inference.stair_nodes import NodeConfig, StairNodeTracker, observe


def pose(position, heading_rad: float) -> np.ndarray:
    """world_T_camera of a level camera at ``position`` (world, z up) looking along
    ``heading_rad`` (from world x towards y): camera x right, y down, z forward."""
    forward = np.array([math.cos(heading_rad), math.sin(heading_rad), 0.0])
    down = np.array([0.0, 0.0, -1.0])
    right = np.cross(down, forward)
    T = np.eye(4)
    T[:3, :3] = np.column_stack((right, down, forward))
    T[:3, 3] = position
    return T


def seen_from(T: np.ndarray, first_w, yaw_deg: float, direction="up", noise=None, sigma=0.02):
    """The estimate a camera at world_T_camera ``T`` reports for a flight whose first step is
    ``first_w`` (world) and whose nosings run at ``yaw_deg`` (world), plus ``noise`` (m)."""
    R, t = T[:3, :3], T[:3, 3]
    yaw = math.radians(yaw_deg)
    x = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    y = np.array([0.0, 0.0, -1.0])
    world_R_stair = np.column_stack((x, y, np.cross(x, y)))
    first_c = R.T @ (np.asarray(first_w, float) - t) + (0 if noise is None else noise)
    return SimpleNamespace(first_step_m=first_c.tolist(), rotation=(R.T @ world_R_stair).tolist(),
                           direction=direction, std={"first_step_m": [sigma] * 3},
                           rise_m=0.17, run_m=0.28, width_m=1.2)


@settings(max_examples=60, deadline=None)
@given(st.floats(-5, 5), st.floats(-5, 5), st.floats(-89, 89), st.floats(-math.pi, math.pi),
       st.floats(0.5, 4.0))
def test_an_exact_estimate_comes_back_to_its_world_position_and_yaw(x, y, yaw, heading, dist):
    first = np.array([x, y, 0.0])
    cam = first - dist * np.array([math.cos(heading), math.sin(heading), 0.0]) + [0, 0, 0.7]
    obs = observe(seen_from(pose(cam, heading), first, yaw), pose(cam, heading), 1.0)
    np.testing.assert_allclose(obs.first_step_w, first, atol=1e-9)
    assert abs(wrap_axial_deg(math.degrees(obs.yaw_rad) - yaw)) < 1e-7


def test_a_flight_seen_from_a_moving_camera_is_one_confirmed_node():
    rng = np.random.default_rng(0)
    first, yaw = np.array([4.0, 1.0, 0.0]), 20.0
    tracker = StairNodeTracker()
    for k in range(30):                      # walking towards it, turning a little
        cam = np.array([0.1 * k, 0.02 * k, 0.7])
        T = pose(cam, math.atan2(first[1] - cam[1], first[0] - cam[0]) + 0.1 * math.sin(k))
        est = seen_from(T, first, yaw, noise=rng.normal(0, 0.05, 3), sigma=0.05)
        tracker.update(est if k % 5 else None, T, 0.1 * k)   # every fifth frame: a miss
    assert len(tracker.nodes) == 1 and len(tracker.confirmed) == 1
    node = tracker.confirmed[0]
    assert node.n_observations == 24 and node.direction == "up"
    # 24 observations of 5 cm noise per axis: the mean within a few of its 1-sigma errors.
    assert np.linalg.norm(node.first_step_w - first) < 0.05
    assert 0.005 < node.std_m < 0.02
    assert abs(node.yaw_deg - yaw) < 0.5
    assert node.rise_m == 0.17 and node.to_json()["confirmed"] is True


def test_a_node_is_centred_on_all_its_frames_saw_of_the_flight():
    # A 1.2 m flight whose nosings run along world x from x = -0.6 to 0.6; frames that turn
    # towards it see its left 0.6 m, then 0.8 m, then all of it (twice), each centring its first
    # step on what it sees; one frame grew its nosing 0.5 m past the flight's left end. The
    # node's first step is the middle of the union its frames agree on, not of the centres.
    first = np.array([0.0, 3.0, 0.0])
    cam = np.array([0.0, 0.0, 0.7])
    T = pose(cam, math.pi / 2)                      # looking along world +y, at the flight
    seen = [((-0.6, 0.0), 0.01), ((-0.6, 0.2), 0.01), ((-1.1, 0.6), 0.04),   # (ends), 1-sigma
            ((-0.6, 0.6), 0.04), ((-0.62, 0.58), 0.04)]
    for cfg, expected in ((NodeConfig(), -0.01), (NodeConfig(centre_on_extent=False), None)):
        tracker = StairNodeTracker(cfg)
        for k, ((lo, hi), sigma) in enumerate(seen):
            est = seen_from(T, first + [0.5 * (lo + hi), 0.0, 0.0], 0.0, sigma=sigma)
            est.width_m = hi - lo
            tracker.update(est, T, 0.1 * k)
        (node,) = tracker.confirmed
        assert abs(node.first_step_w[1] - 3.0) < 1e-9 and abs(node.first_step_w[2]) < 1e-9
        if expected is None:                    # the weighted mean of the centres
            assert node.first_step_w[0] == pytest.approx(-0.21, abs=0.01)
        else:                                   # ends -0.62 .. 0.6; the lone -1.1 not counted
            assert node.first_step_w[0] == pytest.approx(expected, abs=1e-9)


def test_a_yaw_its_frame_doubts_barely_moves_the_node():
    # A climb's first frames on the landing read the flight 12 deg off, and say so (std 2 deg);
    # the frames that read it well (std 0.3 deg) decide the node's yaw.
    first, yaw = np.array([0.0, 3.0, 0.0]), 10.0
    T = pose(np.array([0.0, 0.0, 0.7]), math.pi / 2)
    tracker = StairNodeTracker()
    for k, (err, std) in enumerate([(0.0, 0.3), (0.2, 0.3), (-12.0, 2.0), (-0.2, 0.3)]):
        est = seen_from(T, first, yaw + err)
        est.std["yaw_deg"] = std
        tracker.update(est, T, 0.1 * k)
    (node,) = tracker.confirmed
    # Weighted by the yaws' own errors: 12 deg at 1/44 of the weight of each good frame.
    assert abs(node.yaw_deg - yaw) < 0.3
    # Weighted like the first steps (all alike here), the doubtful frame moved it 3 deg.
    flat = StairNodeTracker()
    for k, err in enumerate([0.0, 0.2, -12.0, -0.2]):
        flat.update(seen_from(T, first, yaw + err), T, 0.1 * k)
    assert flat.confirmed[0].yaw_deg == pytest.approx(yaw - 3.0, abs=0.05)


def test_two_flights_stay_two_nodes_and_one_stray_frame_is_never_confirmed():
    tracker = StairNodeTracker(NodeConfig(min_observations=3))
    up, down = np.array([3.0, 0.0, 0.0]), np.array([3.0, 2.5, 0.0])
    for k in range(6):
        T = pose([0.0, 0.0, 0.7], 0.3)
        tracker.update(seen_from(T, up, 0.0, "up"), T, k)
        tracker.update(seen_from(T, down, 0.0, "down"), T, k)
    T = pose([0.0, 0.0, 0.7], 0.0)
    tracker.update(seen_from(T, [6.0, -3.0, 0.0], 45.0), T, 7)           # a stray
    # Same place, nosings 40 degrees off, or the opposite direction: other nodes.
    tracker.update(seen_from(T, up, 40.0, "up"), T, 8)
    tracker.update(seen_from(T, up, 0.0, "down"), T, 9)
    assert len(tracker.nodes) == 5
    confirmed = sorted(tracker.confirmed, key=lambda n: n.first_step_w[1])
    assert [n.direction for n in confirmed] == ["up", "down"]
    np.testing.assert_allclose(confirmed[0].first_step_w, up, atol=1e-9)
    np.testing.assert_allclose(confirmed[1].first_step_w, down, atol=1e-9)
    assert all(n.n_observations == 1 and not n.confirmed for n in tracker.nodes[2:])
    # An ambiguous frame does not contradict: it joins the up node.
    assert tracker.update(seen_from(T, up, 1.0, "ambiguous"), T, 10) is confirmed[0]


def test_yaw_averages_across_the_wrap_at_90_degrees():
    tracker = StairNodeTracker()
    T = pose([0.0, 0.0, 0.7], 0.0)
    for k, yaw in enumerate((89.0, -89.0, 88.0, -88.0)):
        tracker.update(seen_from(T, [3.0, 0.0, 0.0], yaw), T, k)
    assert len(tracker.nodes) == 1
    assert abs(abs(tracker.nodes[0].yaw_deg) - 90.0) < 0.6


def test_rendered_frames_from_several_poses_fuse_into_the_true_staircase():
    """The pipeline on clean renders from six camera poses, fused with their exact poses: one
    confirmed node at the flight's true first step (world frame)."""
    from stairloc.data.synth.render import CameraSpec, render
    from stairloc.data.synth.staircase import StairSpec
    from stairloc.inference.geometry.gravity import ground_frame_from_gravity
    from stairloc.inference.pipeline import Pipeline

    stair = StairSpec("up", origin_xy=(0.3, 2.6), yaw_rad=math.radians(12))
    pipeline, tracker, truth = Pipeline(), StairNodeTracker(), []
    for k, (x, yaw, pitch) in enumerate([(-0.4, -8, 0), (-0.2, -4, 8), (0.0, 0, 0),
                                         (0.2, 4, 8), (0.4, 8, 0), (0.1, 2, 12)]):
        cam = CameraSpec(pitch_down_deg=pitch, yaw_deg=yaw, x_m=x)
        f = render(stair, cam)
        gframe = ground_frame_from_gravity(f.gravity_camera, cam.height_m)
        res = pipeline.localize(f.rgb, f.depth, f.intrinsics, frame=gframe)
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = cam.world_R_camera, cam.position
        truth.append(cam.world_R_camera @ np.asarray(f.truth["stair"]["first_step_m"])
                     + cam.position)
        tracker.update(res.estimate, T, float(k))
    np.testing.assert_allclose(np.asarray(truth) - truth[0], 0.0, atol=1e-9)  # one flight
    assert len(tracker.confirmed) == 1
    node = tracker.confirmed[0]
    assert node.n_observations >= 5 and node.direction == "up"
    assert np.linalg.norm(node.first_step_w - truth[0]) < 0.05
    nosing = stair.R[:, 0]
    assert abs(wrap_axial_deg(node.yaw_deg - math.degrees(math.atan2(nosing[1], nosing[0])))) < 1.0


def _bottom_and_top(rise: float = 0.17, run: float = 0.28, n: int = 6):
    """A flight going up along world +y: its lowest nosing, its brink, and a camera pose below
    it (looking up the run) and one on its landing (looking back down)."""
    bottom = np.array([0.0, 3.0, rise])
    top = bottom + np.array([0.0, (n - 1) * run, (n - 1) * rise])
    below = pose([0.1, 1.2, 0.7], math.pi / 2)
    above = pose([-0.1, top[1] + 1.5, top[2] + 0.7], -math.pi / 2)
    return bottom, top, below, above


def test_a_flight_seen_from_its_bottom_and_its_top_is_one_node_with_both_ends():
    bottom, top, below, above = _bottom_and_top()
    tracker = StairNodeTracker()
    t = 0.0
    for _ in range(4):                      # climbing towards it: the lowest nosing, ascending
        tracker.update(seen_from(below, bottom, 0.0, "up"), below, t)
        t += 1
    for _ in range(4):                      # from its landing: the brink, descending
        tracker.update(seen_from(above, top, 180.0, "down"), above, t)
        t += 1
    assert len(tracker.nodes) == 1
    node = tracker.nodes[0]
    np.testing.assert_allclose(node.bottom_step_w, bottom, atol=1e-9)
    np.testing.assert_allclose(node.top_step_w, top, atol=1e-9)
    # As seen from the robot's latest view: the brink, going down, away = down the run.
    assert node.direction == "down" and node.n_observations == 8 and node.confirmed
    np.testing.assert_allclose(node.first_step_w, top, atol=1e-9)
    np.testing.assert_allclose(node.away_w, [0.0, -1.0, 0.0], atol=1e-9)
    rec = node.to_json()
    assert rec["bottom_step_w_m"] == pytest.approx(list(bottom))
    assert rec["top_step_w_m"] == pytest.approx(list(top))
    tracker.update(seen_from(below, bottom, 0.0, "up"), below, t)     # back at the bottom
    assert len(tracker.nodes) == 1 and node.direction == "up"
    np.testing.assert_allclose(node.first_step_w, bottom, atol=1e-9)
    np.testing.assert_allclose(node.away_w, [0.0, 1.0, 0.0], atol=1e-9)


@pytest.mark.parametrize("case", ["level", "behind", "rotated", "same_side", "off_line",
                                  "no_join"])
def test_ends_that_geometry_does_not_join_stay_separate_nodes(case):
    bottom, top, below, above = _bottom_and_top()
    cfg = NodeConfig(join_flights=case != "no_join")
    brink, yaw, cam = top.copy(), 180.0, above
    if case == "level":                   # a drop at floor height up the run: another flight
        brink[2] = bottom[2]
    elif case == "behind":                # the brink before the lowest nosing
        brink[1] = bottom[1] - 1.0
    elif case == "rotated":
        yaw = 150.0
    elif case == "same_side":             # a flight going down beyond the top (a hump),
        cam = pose([0.1, 1.2, brink[2] + 0.7], math.pi / 2)   # seen from the bottom's side
        yaw = 0.0
    elif case == "off_line":              # beside the flight, not up its run
        brink[0] += 1.5
    tracker = StairNodeTracker(cfg)
    for k in range(3):
        tracker.update(seen_from(below, bottom, 0.0, "up"), below, k)
    tracker.update(seen_from(cam, brink, yaw, "down"), cam, 3)
    assert len(tracker.nodes) == 2
    assert tracker.nodes[0].top_step_w is None and tracker.nodes[1].bottom_step_w is None


def test_without_a_measured_rise_and_run_any_stair_slope_joins():
    bottom, _top, below, above = _bottom_and_top(rise=0.17, run=0.28)
    for steep, joined in ((0.17, True), (0.9, False)):       # 31 deg; 73 deg is no stair
        brink = bottom + np.array([0.0, 1.4, 1.4 * steep / 0.28])
        tracker = StairNodeTracker()
        up = seen_from(below, bottom, 0.0, "up")
        up.rise_m = up.run_m = None
        tracker.update(up, below, 0.0)
        down = seen_from(above, brink, 180.0, "down")
        down.rise_m = down.run_m = None
        tracker.update(down, above, 1.0)
        assert (len(tracker.nodes) == 1) is joined
