"""The last localized flight's region carried over a sequence's detector misses: its box in 3D,
moved with the camera's pose, expiring, gated, and what the pipeline does with it."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from test_stair_nodes import pose

from stairloc.inference.common.errors import InputError
from stairloc.inference.geometry.camera import Intrinsics, project
from stairloc.inference.pipeline import LocalizationResult, Pipeline
from stairloc.inference.region_carry import (
    CARRY_GATE_M,
    RegionCarry,
    flight_corners,
    localize_carried,
)

INTR = Intrinsics(380.0, 380.0, 320.0, 240.0, 640, 480)
FIRST_W = np.array([0.2, 3.0, 0.17])          # world, z up: a flight 3 m ahead of the start


def _estimate(T: np.ndarray, first_w=FIRST_W, yaw_deg: float = 0.0, direction: str = "up",
              rise: float | None = 0.17, run: float | None = 0.28, n_steps: int = 5):
    """The estimate a camera at world_T_camera ``T`` reports (camera frame) of a flight whose
    nosings run along world x rotated by ``yaw_deg``, climbing away along world +y."""
    R, t = T[:3, :3], T[:3, 3]
    yaw = math.radians(yaw_deg)
    x = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    down = np.array([0.0, 0.0, -1.0])
    world_R_stair = np.column_stack((x, down, np.cross(x, down)))
    return SimpleNamespace(first_step_m=(R.T @ (np.asarray(first_w) - t)).tolist(),
                           rotation=(R.T @ world_R_stair).tolist(), direction=direction,
                           rise_m=rise, run_m=run, width_m=1.0, n_steps=n_steps)


def _result(estimate, roi=(250, 200, 400, 330), source="stair_up"):
    return SimpleNamespace(estimate=estimate, roi=roi, detection={"source": source})


def test_the_box_spans_the_width_and_the_steps_up_or_down():
    T = pose([0.0, 0.0, 0.7], math.radians(90))
    up = flight_corners(_estimate(T))
    first_c = np.asarray(_estimate(T).first_step_m)
    # The nosings run along camera x here: the box is the flight's 1 m wide.
    assert np.ptp(up[:, 0]) == pytest.approx(1.0)
    # Four steps up and away: 4 runs farther (camera z) and 4 rises higher (camera -y) than the
    # first nosing, down to the floor a rise below it.
    assert up[:, 2].max() - first_c[2] == pytest.approx(4 * 0.28)
    assert first_c[1] - up[:, 1].min() == pytest.approx(4 * 0.17)
    assert up[:, 1].max() - first_c[1] == pytest.approx(0.17)
    down = flight_corners(_estimate(T, direction="down"))
    assert down[:, 1].max() - first_c[1] == pytest.approx(5 * 0.17)    # below the brink
    brink = flight_corners(_estimate(T, direction="down", rise=None, run=None, n_steps=1))
    assert brink[:, 2].max() - first_c[2] == pytest.approx(1.0)
    assert brink[:, 1].max() - first_c[1] == pytest.approx(0.5)


def test_without_poses_the_region_is_the_last_one_widened_until_it_expires():
    carry = RegionCarry(max_frames=2, margin=0.1)
    assert carry.region(INTR) is None
    carry.update(_result(_estimate(np.eye(4)), roi=(100, 100, 200, 150)))
    assert carry.region(INTR) == (90, 95, 210, 155)
    miss = _result(None, roi=None)
    carry.update(miss)
    assert carry.region(INTR) == (90, 95, 210, 155)       # one miss: still offered
    carry.update(miss)
    assert carry.region(INTR) is None                     # two: gone
    with pytest.raises(ValueError, match="max_frames"):
        RegionCarry(max_frames=0)


def test_with_poses_the_region_follows_the_flight_into_the_new_view():
    carry = RegionCarry(max_frames=5, margin=0.0)
    T0 = pose([0.0, 0.0, 0.7], math.radians(90))          # looking along world +y
    carry.update(_result(_estimate(T0)), T0)
    same = carry.region(INTR, T0)
    px = project(flight_corners(_estimate(T0)), INTR)
    assert same == (math.floor(px[:, 0].min()), math.floor(px[:, 1].min()),
                    math.ceil(px[:, 0].max()), math.ceil(px[:, 1].max()))
    # Turned 15 degrees to the left: the flight moves right in the image, by the turn's pixels.
    T1 = pose([0.0, 0.0, 0.7], math.radians(105))
    turned = carry.region(INTR, T1)
    shift = turned[0] - same[0]
    assert 0.8 * 380 * math.tan(math.radians(15)) < shift < 1.6 * 380 * math.tan(math.radians(15))
    # Facing away, the flight is out of view: no region.
    assert carry.region(INTR, pose([0.0, 0.0, 0.7], math.radians(-90))) is None
    expected = carry.expected_first_step(T1)
    np.testing.assert_allclose(expected, _estimate(T1).first_step_m, atol=1e-9)


class _FakePipeline:
    """localize() returning what it is told, recording the carried region it was given."""

    def __init__(self, estimates):
        self.estimates, self.carried = list(estimates), []

    def localize(self, rgb, depth, intr, frame=None, carried_roi=None):
        self.carried.append(carried_roi)
        est = self.estimates.pop(0)
        source = "stair_up" if carried_roi is None else "carried"
        return LocalizationResult(
            detected=est is not None, reason=None if est else "the detector found no staircase",
            roi=carried_roi or ((250, 200, 400, 330) if est else None), line_backend="lsd",
            estimate=est, segments=None, kept=np.zeros(0, int), parallel=np.zeros(0, bool),
            timings_ms={}, detection={"source": source} if est or carried_roi else None)


def test_a_flight_found_in_the_carried_region_must_be_the_carried_one():
    T = [pose([0.0, 0.1 * k, 0.7], math.radians(90)) for k in range(4)]
    far = FIRST_W + [CARRY_GATE_M + 0.4, 0.0, 0.0]
    near = FIRST_W + [0.05, 0.0, 0.0]
    fake = _FakePipeline([_estimate(T[0]), None, _estimate(T[2], far), _estimate(T[3], near)])
    carry = RegionCarry(max_frames=5)
    out = [localize_carried(fake, carry, None, None, INTR, None, T[k]) for k in range(4)]
    assert fake.carried[0] is None and all(c is not None for c in fake.carried[1:])
    assert [r.detected for r in out] == [True, False, False, True]
    assert "lies 1.00 m from it" in out[2].reason and out[2].estimate is None
    plain = _FakePipeline([None])
    assert localize_carried(plain, None, None, None, INTR).detected is False
    assert plain.carried == [None]


def test_the_pipeline_takes_a_carried_region_only_where_the_detector_finds_nothing():
    rng = np.random.default_rng(0)
    rgb = rng.integers(90, 110, (480, 640, 3), dtype=np.uint8)      # nothing to detect
    depth = np.full((480, 640), 2.0, np.float32)                     # a wall: no brink
    pipeline = Pipeline.open()
    result = pipeline.localize(rgb, depth, INTR, carried_roi=(100, 120, 300, 260))
    assert result.detection == {"source": "carried"} and result.roi == (100, 120, 300, 260)
    assert not result.detected
    assert pipeline.localize(rgb, depth, INTR).roi is None
    with pytest.raises(InputError, match="roi"):
        pipeline.localize(rgb, depth, INTR, carried_roi=(100, 120, 900, 260))
