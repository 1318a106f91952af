"""Depth rise proposals: treads going up from the floor, for ascending flights the detector
misses (inference/geometry/rise_proposal.py).

Analytic depth images of a floor with solid boxes on it (tests/floor_scenes.py): a flight is a
box per step. Camera frame: OpenCV optical, metres; yaw in degrees on the ground.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from floor_scenes import INTR, boxes_depth, camera_frame, demo_frame, flight_boxes
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from stairloc.inference.geometry.camera import project
from stairloc.inference.geometry.rise_proposal import (
    RiseProposal,
    RiseProposalConfig,
    confirms,
    propose_rise_roi,
)

CFG = RiseProposalConfig()


def _noisy(depth: np.ndarray, seed: int, noise_z2: float = 0.0022) -> np.ndarray:
    """The benchmark's analytic sensor noise: sigma(z) = noise_z2 z^2, holes kept."""
    rng = np.random.default_rng(seed)
    noisy = depth + noise_z2 * depth.astype(np.float64) ** 2 * rng.standard_normal(depth.shape)
    return np.where(depth > 0, noisy, 0.0).astype(np.float32)


def _first_riser_px(frame, first_m, rise_m, yaw_deg):
    """Image point of the middle of the first riser (its half height), pixels."""
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    g = np.array([[-first_m * s, frame.camera_height_m - rise_m / 2, first_m * c]])
    return project(frame.to_camera(g), INTR)[0]


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(height=st.floats(0.5, 1.2), pitch=st.floats(0.0, 20.0), first=st.floats(1.5, 5.0),
       yaw=st.floats(-20.0, 20.0), rise=st.floats(0.12, 0.20), run=st.floats(0.25, 0.35),
       seed=st.integers(0, 1000))
def test_an_ascending_flight_is_proposed_around_its_steps_with_its_rise(height, pitch, first,
                                                                       yaw, rise, run, seed):
    frame = camera_frame(pitch, height)
    px = _first_riser_px(frame, first, rise, yaw)
    assume(20 < px[0] < INTR.width - 20 and 20 < px[1] < INTR.height - 20)
    depth = _noisy(boxes_depth(frame, flight_boxes(first, rise, run, 6), yaw_deg=yaw), seed)
    found = propose_rise_roi(depth, INTR, frame)
    assert found is not None
    assert found.rise_m == pytest.approx(rise, abs=0.015)
    x0, y0, x1, y1 = found.roi
    assert x0 <= px[0] <= x1 and y0 <= px[1] <= y1


@pytest.mark.parametrize("name,boxes", [
    ("bench", [(2.0, 2.4, -0.8, 0.8, 0.42, 0.46)]),
    ("kerb", [(2.0, 6.0, -3.0, 3.0, 0.0, 0.12)]),
    ("single step", [(2.0, 2.3, -0.6, 0.6, 0.0, 0.17)]),
    # Shelves stack level boards a rise apart, but all at one distance.
    ("shelves", [(2.5, 2.85, -0.6, 0.6, h, h + 0.02) for h in (0.2, 0.4, 0.6, 0.8, 1.0)]),
    ("floor", []),
])
def test_one_level_or_stacked_boards_are_no_flight(name, boxes):
    frame = camera_frame(0.0, 0.7)
    assert propose_rise_roi(_noisy(boxes_depth(frame, boxes), 1), INTR, frame) is None


def test_a_box_in_front_of_the_flight_does_not_split_its_region():
    frame = camera_frame(0.0, 0.7)
    first, rise, run, width = 4.0, 0.17, 0.28, 1.6
    crate = (2.0, 2.4, -0.25, 0.25, 0.0, 0.45)          # hides the middle of the flight
    depth = _noisy(boxes_depth(frame, flight_boxes(first, rise, run, 6, width_m=width)
                               + [crate]), 4)
    found = propose_rise_roi(depth, INTR, frame)
    assert found is not None and found.rise_m == pytest.approx(rise, abs=0.015)
    ends = project(frame.to_camera(np.array([[-width / 2, 0.7 - rise / 2, first],
                                             [width / 2, 0.7 - rise / 2, first]])), INTR)
    x0, _, x1, _ = found.roi
    assert x0 <= ends[0, 0] + 25 and x1 >= ends[1, 0] - 25
    # Without the flight, the crate alone (one level top) is nothing.
    assert propose_rise_roi(_noisy(boxes_depth(frame, [crate]), 4), INTR, frame) is None


def test_a_wall_or_no_depth_at_all_is_no_flight():
    frame = camera_frame(0.0, 0.7)
    for depth in (np.full((INTR.height, INTR.width), 2.0, np.float32),
                  np.zeros((INTR.height, INTR.width), np.float32)):
        assert propose_rise_roi(depth, INTR, frame) is None
        assert propose_rise_roi(depth, INTR, replace(frame, camera_height_m=None)) is None


def test_without_a_camera_height_the_floor_is_found_in_the_image():
    frame = camera_frame(10.0, 0.8)
    depth = _noisy(boxes_depth(frame, flight_boxes(2.5, 0.16, 0.3, 6)), 2)
    with_height = propose_rise_roi(depth, INTR, frame)
    without = propose_rise_roi(depth, INTR, replace(frame, camera_height_m=None))
    assert with_height is not None and without is not None
    assert without.rise_m == pytest.approx(with_height.rise_m, abs=0.005)
    assert without.floor_height_m == pytest.approx(-0.8, abs=0.02)


def test_confirmation_needs_an_ascending_estimate_of_the_rise_inside_the_region():
    p = RiseProposal((200, 150, 400, 350), 0.17, 20, -0.7)
    inside = np.array([0.0, 0.3, 3.0])            # projects to (319.5, 292)
    assert confirms(p, "up", 0.18, inside, INTR, CFG)
    assert not confirms(p, "down", 0.18, inside, INTR, CFG)
    assert not confirms(p, "ambiguous", 0.18, inside, INTR, CFG)
    assert not confirms(p, "up", None, inside, INTR, CFG)
    assert not confirms(p, "up", 0.22, inside, INTR, CFG)
    assert not confirms(p, "up", 0.18, np.array([1.5, 0.3, 3.0]), INTR, CFG)   # beside it
    below = np.array([0.0, 0.9, 3.0])            # (319.5, 397): hidden steps below the treads
    assert confirms(p, "up", 0.18, below, INTR, CFG)
    assert not confirms(p, "up", 0.18, np.array([0.0, -0.6, 3.0]), INTR, CFG)  # above it


def test_an_ascending_flight_the_detector_misses_is_found_from_depth():
    pytest.importorskip("onnxruntime")
    from stairloc.inference.bundle import DEFAULT_BUNDLE
    from stairloc.inference.pipeline import Pipeline

    f, g = demo_frame("up-2m-front")
    pipeline = Pipeline.from_bundle(DEFAULT_BUNDLE)
    pipeline._detect_roi = lambda rgb: (None, None)     # a detector that finds no box
    res = pipeline.localize(f.rgb, f.depth, f.intrinsics, frame=g)
    assert res.detected and res.detection["source"] == "depth-rise"
    assert res.estimate.direction == "up"
    assert res.detection["rise_m"] == pytest.approx(f.truth["stair"]["rise_m"], abs=0.02)
    truth = f.truth["stair"]["first_step_m"]
    assert np.linalg.norm(np.subtract(res.estimate.first_step_m, truth)) < 0.05
    pipeline.config = replace(pipeline.config,
                              rise=replace(pipeline.config.rise, enabled=False))
    off = pipeline.localize(f.rgb, f.depth, f.intrinsics, frame=g)
    assert not off.detected and off.reason == "the detector found no staircase"
