"""Depth brink proposals: where the floor ends in a drop, for descending flights the detector
misses. Analytic depth images of a floor that ends at a known distance (camera frame: OpenCV
optical, metres)."""

from __future__ import annotations

import math

import floor_scenes
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stairloc.inference.config import PipelineConfig
from stairloc.inference.geometry.brink import BrinkProposalConfig, confirms, propose_brink_roi
from stairloc.inference.geometry.camera import project
from stairloc.inference.geometry.gravity import ground_frame_from_gravity

INTR = floor_scenes.INTR
_frame = floor_scenes.camera_frame
_depth = floor_scenes.floor_depth
_edge_row = floor_scenes.edge_row


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.floats(0.4, 1.2), st.floats(0.0, 20.0), st.floats(1.8, 5.0), st.floats(0.15, 1.5),
       st.sampled_from(["drop", "void"]))
def test_the_floor_edge_before_a_drop_is_proposed_on_its_image_row(height, pitch, edge, drop,
                                                                   beyond):
    frame = _frame(pitch, height)
    row = _edge_row(frame, edge, INTR.cx)
    if not 0.15 * INTR.height < row < 0.9 * INTR.height:
        return  # the edge is out of view or too near the image bottom for a floor run
    prop = propose_brink_roi(_depth(frame, edge, beyond, drop), INTR, frame)
    assert prop is not None
    cfg = BrinkProposalConfig()
    # Sampled every step_px rows: the floor's last sample is within a step of the edge.
    assert abs(prop.slope * INTR.cx + prop.offset - row) <= cfg.step_px + 1.5
    assert abs(prop.slope) < 0.02                      # a level edge across the image
    x0, y0, x1, y1 = prop.roi
    assert y0 < row < y1 and x1 - x0 > 0.8 * INTR.width


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.floats(0.4, 1.2), st.floats(0.0, 20.0), st.floats(1.8, 5.0))
def test_a_floor_that_meets_a_wall_proposes_nothing(height, pitch, edge):
    frame = _frame(pitch, height)
    assert propose_brink_roi(_depth(frame, edge, "wall"), INTR, frame) is None


def test_the_nearest_of_several_floor_edges_is_proposed_and_a_turned_one_follows_its_line():
    frame = _frame(10.0, 0.7)
    near = _depth(frame, 2.0, "drop")
    far = _depth(frame, 3.5, "void")
    both = near.copy()
    both[:, :200] = far[:, :200]  # the left part of the floor goes on to a farther edge
    prop = propose_brink_roi(both, INTR, frame)
    assert prop is not None
    assert abs(prop.slope * INTR.cx + prop.offset - _edge_row(frame, 2.0, INTR.cx)) < 6
    turned = propose_brink_roi(_depth(frame, 2.5, "drop", yaw_deg=20.0), INTR, frame)
    c, s = math.cos(math.radians(20.0)), math.sin(math.radians(20.0))
    ends = project(frame.to_camera(np.array([[x, 0.7, (2.5 + x * s) / c] for x in (-1.0, 1.0)])),
                   INTR)
    slope = (ends[1, 1] - ends[0, 1]) / (ends[1, 0] - ends[0, 0])
    assert turned is not None and abs(turned.slope - slope) < 0.01  # the edge's own line
    assert abs(turned.slope * ends[0, 0] + turned.offset - ends[0, 1]) < 6


def test_confirmation_needs_the_estimate_on_the_line_and_along_it():
    frame = _frame(0.0, 0.7)
    prop = propose_brink_roi(_depth(frame, 2.5, "drop"), INTR, frame)
    cfg = BrinkProposalConfig()
    on_edge = np.array([0.0, 0.7, 2.5])

    def along(yaw_deg):           # a nosing direction at this yaw on the ground, camera frame
        yaw = math.radians(yaw_deg)
        return frame.to_camera(np.array([[math.cos(yaw), 0.0, math.sin(yaw)]]))[0]

    assert confirms(prop, on_edge, along(0.0), INTR, cfg)
    assert not confirms(prop, on_edge, along(60.0), INTR, cfg)        # runs across the line
    assert not confirms(prop, np.array([0.0, 0.7, 4.0]), along(0.0), INTR, cfg)  # elsewhere
    assert not confirms(prop, np.array([6.0, 0.7, 2.5]), along(0.0), INTR, cfg)  # beyond ends


def test_a_descending_flight_the_detector_misses_is_found_from_depth():
    pytest.importorskip("onnxruntime")
    from dataclasses import replace

    from floor_scenes import demo_frame

    from stairloc.inference.bundle import DEFAULT_BUNDLE
    from stairloc.inference.pipeline import Pipeline

    f, g = demo_frame("down-2m-front")

    pipeline = Pipeline.from_bundle(DEFAULT_BUNDLE)
    res = pipeline.localize(f.rgb, f.depth, f.intrinsics, frame=g)
    assert res.detected and res.detection["source"] == "depth-brink"
    assert res.estimate.direction == "down"
    truth = f.truth["stair"]["first_step_m"]
    assert np.linalg.norm(np.subtract(res.estimate.first_step_m, truth)) < 0.05
    pipeline.config = replace(pipeline.config,
                              brink=replace(pipeline.config.brink, enabled=False),
                              detector=replace(pipeline.config.detector,
                                               whole_image_on_miss=False))
    off = pipeline.localize(f.rgb, f.depth, f.intrinsics, frame=g)
    assert not off.detected and off.reason == "the detector found no staircase"


def test_brink_config_is_checked(tmp_path):
    from stairloc.inference.common.errors import ConfigError
    from stairloc.inference.config import load_config

    assert PipelineConfig().brink.enabled
    (tmp_path / "p.yaml").write_text("brink:\n  min_columns: 1.5\n")
    with pytest.raises(ConfigError, match=r"brink\.min_columns"):
        load_config(tmp_path / "p.yaml")
    (tmp_path / "q.yaml").write_text("brink:\n  enabled: maybe\n")
    with pytest.raises(ConfigError, match=r"brink\.enabled"):
        load_config(tmp_path / "q.yaml")


def test_without_a_camera_height_the_floor_is_the_commonest_low_height():
    with_h = _frame(10.0, 0.7)
    depth = _depth(with_h, 3.0, "drop")
    no_h = ground_frame_from_gravity(with_h.gravity, None)
    a, b = propose_brink_roi(depth, INTR, with_h), propose_brink_roi(depth, INTR, no_h)
    assert a is not None and b is not None
    assert b.floor_height_m == pytest.approx(-0.7, abs=0.02)
    assert b.roi == a.roi and b.slope == pytest.approx(a.slope)


def _floor_ends_by_walking(on_floor, valid, near, drop, max_hole, beyond=2, need=2):
    """The column walk written plainly, one column and one sample at a time (the oracle)."""
    n_rows, n_cols = on_floor.shape
    out = np.full(n_cols, -1)
    for j in range(n_cols):
        col = on_floor[:, j]
        if not col[-2:].any():
            continue
        i = n_rows - 1
        while i > 0 and not col[i]:
            i -= 1
        while i > 0:
            nxt = next((k for k in range(i - 1, max(-1, i - 2 - max_hole), -1)
                        if col[k] or valid[k, j]), None)
            if nxt is None or not col[nxt]:
                break
            i = nxt
        if i == 0 or not near[i, j]:
            continue
        window = slice(max(0, i - beyond), i)
        if (drop[window, j].sum() >= min(need, i - window.start)
                and not on_floor[window, j].any()):
            out[j] = i
    return out


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 10_000), rows=st.integers(2, 40), cols=st.integers(1, 30),
       p_valid=st.floats(0.3, 1.0), p_floor=st.floats(0.0, 1.0), max_hole=st.integers(0, 4),
       beyond=st.integers(1, 9), need_share=st.floats(0.0, 1.0))
def test_the_vectorised_floor_walk_matches_the_plain_one(seed, rows, cols, p_valid, p_floor,
                                                         max_hole, beyond, need_share):
    from stairloc.inference.geometry.brink import _floor_ends

    rng = np.random.default_rng(seed)
    valid = rng.random((rows, cols)) < p_valid
    on_floor = valid & (rng.random((rows, cols)) < p_floor)
    near = rng.random((rows, cols)) < 0.8
    drop = ~on_floor & (rng.random((rows, cols)) < 0.7)
    need = max(1, round(need_share * beyond))
    np.testing.assert_array_equal(
        _floor_ends(on_floor, valid, near, drop, max_hole, beyond, need),
        _floor_ends_by_walking(on_floor, valid, near, drop, max_hole, beyond, need))


@pytest.mark.parametrize("dist", [(), (0.1, -0.05, 0.001, 0.002, 0.01)])
def test_grid_heights_match_each_pixels_own_ray(dist):
    # A pinhole's rays are computed per row and per column; a distorted lens's per pixel.
    from stairloc.inference.geometry.brink import _grid_heights
    from stairloc.inference.geometry.camera import Intrinsics, unproject

    intr = Intrinsics(500.0, 505.0, 321.0, 238.0, 640, 480, dist)
    frame = _frame(12.0, 0.8)
    rng = np.random.default_rng(3)
    depth = rng.uniform(0.5, 6.0, (480, 640)).astype(np.float32)
    depth[rng.random(depth.shape) < 0.1] = 0.0
    rows, cols = np.arange(3, 480, 7), np.arange(5, 640, 9)
    g = _grid_heights(depth, rows, cols, intr, frame, 0.1, 10.0)
    uu, vv = np.meshgrid(cols.astype(float), rows.astype(float))
    z = depth[np.ix_(rows, cols)].astype(float)
    pts = unproject(np.column_stack((uu.ravel(), vv.ravel())), z.ravel(), intr)
    want = -frame.to_ground(pts)[:, 1].reshape(z.shape)
    valid = z > 0.1
    np.testing.assert_allclose(g.height[valid], want[valid], rtol=1e-12, atol=1e-12)
    assert np.all(np.isnan(g.height[~valid]))
    np.testing.assert_allclose(g.ray_len * z, np.linalg.norm(pts, axis=1).reshape(z.shape),
                               rtol=1e-12)


def test_a_detector_box_on_clutter_gives_way_to_the_brink_elsewhere_in_view():
    """The detector boxes something that is no staircase (a bush) while the flight's brink
    lies elsewhere: the box gives no staircase, and the depth proposal's region is tried."""
    pytest.importorskip("onnxruntime")
    from dataclasses import replace

    from floor_scenes import demo_frame

    from stairloc.inference.bundle import DEFAULT_BUNDLE
    from stairloc.inference.detector import Detections
    from stairloc.inference.pipeline import Pipeline

    class OnClutter:
        names = ("stair_up",)
        last_net_ms = 5.0

        def detect(self, rgb):                    # the top-left corner: no staircase there
            return Detections(np.array([[0.0, 0.0, 120.0, 90.0]]), np.array([0.4]),
                              np.array([0]))

    f, g = demo_frame("down-2m-front")
    pipeline = Pipeline.from_bundle(DEFAULT_BUNDLE)
    pipeline.detector = OnClutter()
    res = pipeline.localize(f.rgb, f.depth, f.intrinsics, frame=g)
    assert res.detected and res.detection["source"] == "depth-brink"
    assert res.detection["detector"]["conf"] == pytest.approx(0.4)
    assert res.estimate.direction == "down"
    truth = f.truth["stair"]["first_step_m"]
    assert np.linalg.norm(np.subtract(res.estimate.first_step_m, truth)) < 0.05
    assert res.timings_ms["total"] == pytest.approx(sum(
        v for k, v in res.timings_ms.items() if k != "total"))
    assert res.net_ms["detector"] == pytest.approx(5.0)     # the first pass's network time
    pipeline.config = replace(pipeline.config, detector=replace(pipeline.config.detector,
                                                                propose_on_refusal=False))
    off = pipeline.localize(f.rgb, f.depth, f.intrinsics, frame=g)
    assert not off.detected and off.detection["conf"] == pytest.approx(0.4)
