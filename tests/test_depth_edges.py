"""Segments from depth (inference/lines/depth_edges.py): the levelness of planes at any camera
tilt (hypothesis), nosings found on exact renders where the image has none, the strided path for
large regions, the contrast filter on noise, and the pipeline's fallback."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_scene_gravity import INTR, tilted_gravity

from stairloc.data.synth.render import CameraSpec, render
from stairloc.data.synth.staircase import StairSpec
from stairloc.inference.common.errors import ConfigError
from stairloc.inference.config import PipelineConfig, load_config
from stairloc.inference.geometry.camera import Intrinsics, project
from stairloc.inference.geometry.gravity import ground_frame_from_gravity
from stairloc.inference.lines.depth_edges import DepthEdgeDetector, DepthEdgesConfig, levelness
from stairloc.inference.pipeline import Pipeline

CFG = DepthEdgesConfig()


def plane_depth(normal: np.ndarray, offset_m: float, intr: Intrinsics = INTR) -> np.ndarray:
    """z-depth (metres) of the plane n.X = offset (camera frame), NaN where the ray misses it."""
    u, v = np.meshgrid(np.arange(intr.width), np.arange(intr.height))
    rays = np.stack([(u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy, np.ones_like(u, float)],
                    axis=-1)
    denom = rays @ normal
    with np.errstate(divide="ignore", invalid="ignore"):
        z = offset_m / denom
    return np.where((z > 0.1) & (z < 10.0), z, np.nan)


@settings(max_examples=40, deadline=None)
@given(pitch=st.floats(-20.0, 50.0), roll=st.floats(-15.0, 15.0),
       tilt=st.floats(0.0, 90.0), height=st.floats(0.5, 2.0))
def test_levelness_of_a_plane_is_its_normal_against_up(pitch, roll, tilt, height):
    gravity = tilted_gravity(pitch, roll)
    up = -gravity
    # A plane tilted ``tilt`` degrees from level about an axis perpendicular to up, facing the
    # camera, ``height`` metres away along its normal.
    side = np.cross(up, [0.0, 0.0, 1.0])
    side /= np.linalg.norm(side)
    t = math.radians(tilt)
    facing = np.cross(side, up)                  # horizontal, towards or away from the camera
    if facing[2] > 0:
        facing = -facing
    normal = math.cos(t) * up + math.sin(t) * facing   # towards the camera (n.X < 0 on it)
    depth = plane_depth(-normal, height)
    if np.isfinite(depth).mean() < 0.2:
        return                                    # the plane is hardly in view
    level, good = levelness(depth, INTR, up, (0, 0, INTR.width, INTR.height), CFG, 0.1, 10.0)
    inside = good & np.isfinite(depth)
    assert inside.mean() > 0.1
    np.testing.assert_allclose(np.median(level[inside]), math.cos(t), atol=2e-3)
    assert np.percentile(np.abs(level[inside] - math.cos(t)), 95) < 0.01


def _nosing_rows(frame) -> list[tuple[float, float]]:
    """Image (u, v) midpoints of the rendered nosings."""
    mids = frame.nosings_camera.mean(axis=1)
    return [tuple(p) for p in project(mids[mids[:, 2] > 0.2], frame.intrinsics)]


def test_depth_segments_lie_on_the_nosings_of_an_exact_render():
    stair = StairSpec("up", origin_xy=(0.0, 2.5), n_steps=6)
    frame = render(stair, CameraSpec(pitch_down_deg=10.0))
    found = DepthEdgeDetector().detect(frame.depth, frame.intrinsics, frame.gravity_camera, None,
                                       CFG)
    assert len(found) >= 6
    horizontal = found.xyxy[np.abs(found.xyxy[:, 3] - found.xyxy[:, 1])
                            < 0.2 * np.abs(found.xyxy[:, 2] - found.xyxy[:, 0])]
    # Every visible nosing has a near-horizontal segment through it. The levelness edge lies a
    # few pixels off a crease, towards the riser (the plane window straddles the crease):
    # within 6 px here; the geometry reads depth on both sides of a segment anyway. (The top
    # nosing, with only the far background beyond it, is left out.)
    for seg in frame.visible_segments[:-1]:
        (u0, v0, u1, v1) = seg
        mid_u, mid_v = 0.5 * (u0 + u1), 0.5 * (v0 + v1)
        covers = (np.minimum(horizontal[:, 0], horizontal[:, 2]) <= mid_u) & (
            np.maximum(horizontal[:, 0], horizontal[:, 2]) >= mid_u)
        t = (mid_u - horizontal[:, 0]) / np.where(horizontal[:, 2] != horizontal[:, 0],
                                                  horizontal[:, 2] - horizontal[:, 0], 1.0)
        v_at = horizontal[:, 1] + t * (horizontal[:, 3] - horizontal[:, 1])
        assert (covers & (np.abs(v_at - mid_v) <= 6.0)).any(), (seg, horizontal)


def test_a_large_region_is_strided_and_mapped_back_to_image_pixels():
    stair = StairSpec("up", origin_xy=(0.0, 1.8), n_steps=6)
    frame = render(stair, CameraSpec(pitch_down_deg=15.0))
    det = DepthEdgeDetector()
    full = det.detect(frame.depth, frame.intrinsics, frame.gravity_camera, None,
                      dataclasses.replace(CFG, max_side_px=10_000))
    strided = det.detect(frame.depth, frame.intrinsics, frame.gravity_camera, None,
                         dataclasses.replace(CFG, max_side_px=320))   # 640 px: stride 2
    assert len(full) and len(strided)
    # Each long strided segment's midpoint lies within 3 px of a full-resolution segment.
    def mids(s):
        return 0.5 * (s.xyxy[:, :2] + s.xyxy[:, 2:])
    long = strided.lengths > 60
    assert long.sum() >= 3
    d = np.linalg.norm(mids(strided)[long][:, None] - mids(full)[None], axis=2)
    # Distance to the nearest full segment's line rather than midpoint: segments break
    # differently; compare rows of near-horizontal ones.
    near = d.min(axis=1)
    assert np.median(near) < 40
    rows_full = np.sort(mids(full)[full.lengths > 60][:, 1])
    for row in mids(strided)[long][:, 1]:
        assert np.min(np.abs(rows_full - row)) <= 3.0


def test_noise_on_a_floor_gives_no_segments():
    gravity = tilted_gravity(20.0, 0.0)
    depth = plane_depth(gravity, 1.2)
    rng = np.random.default_rng(0)
    noisy = depth * (1 + 0.02 * rng.standard_normal(depth.shape))   # 2.4 cm at 1.2 m
    found = DepthEdgeDetector().detect(noisy, INTR, gravity, (100, 300, 540, 470), CFG)
    assert len(found) == 0, found.xyxy
    # Without the contrast filter the same noise gives segments: the filter is what drops them.
    loose = DepthEdgeDetector().detect(noisy, INTR, gravity, (100, 300, 540, 470),
                                       dataclasses.replace(CFG, min_contrast=0.0))
    assert len(loose) > 0


def test_nothing_to_find_in_a_region_without_depth():
    depth = np.full((INTR.height, INTR.width), np.nan)
    found = DepthEdgeDetector().detect(depth, INTR, np.array([0.0, 1.0, 0.0]), (0, 0, 200, 200),
                                       CFG)
    assert len(found) == 0


def _textureless(frame):
    """The frame's colour replaced by one flat grey: no image line anywhere."""
    return np.full_like(frame.rgb, 128)


def _depth_only(frame, **depth_edges):
    """The pipeline on ``frame`` with a flat grey image (so every segment comes from depth),
    the whole image as the region, the true gravity and camera height."""
    cfg = PipelineConfig()
    cfg = dataclasses.replace(cfg, lines=dataclasses.replace(
        cfg.lines, depth_edges=dataclasses.replace(cfg.lines.depth_edges, **depth_edges)))
    g = ground_frame_from_gravity(frame.gravity_camera, frame.camera.height_m)
    roi = (0, 0, frame.intrinsics.width, frame.intrinsics.height)
    return Pipeline(cfg).localize(_textureless(frame), frame.depth, frame.intrinsics, frame=g,
                                  roi=roi)


SCENES = [
    (StairSpec("up", origin_xy=(0.0, 2.5), n_steps=6), CameraSpec(pitch_down_deg=10.0)),
    (StairSpec("up", origin_xy=(0.5, 3.0), yaw_rad=math.radians(20), n_steps=6),
     CameraSpec(pitch_down_deg=15.0)),
    (StairSpec("up", origin_xy=(0.0, 1.5), n_steps=5, rise=0.15, run=0.3),
     CameraSpec(pitch_down_deg=30.0)),
    (StairSpec("down", origin_xy=(0.0, 2.0), n_steps=6), CameraSpec(pitch_down_deg=25.0)),
]


@pytest.mark.parametrize("stair,camera", SCENES)
def test_depth_alone_localizes_the_staircase(stair, camera):
    frame = render(stair, camera)
    res = _depth_only(frame)
    e = res.estimate
    assert e is not None, res.reason
    assert e.direction == stair.direction
    assert res.extra["diagnostics"]["depth_segments"] > 0
    np.testing.assert_allclose(e.first_step_m, frame.nosings_camera[0].mean(axis=0), atol=0.025)
    if stair.direction == "up":
        assert abs(e.rise_m - stair.rise) < 0.01 and abs(e.run_m - stair.run) < 0.01


def test_without_the_snap_the_crease_offset_costs_the_first_step():
    # The snap onto the depth profile's break is what puts the first nosing right: without it
    # the segment lies on the riser and its depth is read off the tread's extension. (It came
    # out a whole step off, 0.1 m and more, until a floor edge could no longer be an ascending
    # flight's first nosing; then 9 cm off, against 2.5 cm with the snap; with the depth read
    # from the surface beside each segment, depth.surface_band_px, not found at all.)
    stair, camera = SCENES[0]
    frame = render(stair, camera)
    e = _depth_only(frame, snap_px=0).estimate
    assert e is None or np.linalg.norm(
        np.asarray(e.first_step_m) - frame.nosings_camera[0].mean(axis=0)) > 0.05


@pytest.mark.parametrize("mode,found", [("fallback", True), ("always", True), ("never", False)])
def test_modes_decide_whether_depth_segments_are_used(mode, found):
    stair, camera = SCENES[0]
    res = _depth_only(render(stair, camera), mode=mode)
    assert (res.estimate is not None) == found, res.reason
    if not found:
        assert res.reason == "no line segments found"


def test_whole_image_runs_never_use_depth_segments():
    stair = StairSpec("up", origin_xy=(0.0, 2.5), n_steps=6)
    frame = render(stair, CameraSpec(pitch_down_deg=10.0))
    pipe = Pipeline(PipelineConfig())                  # no detector, no region: whole image
    g = ground_frame_from_gravity(frame.gravity_camera, frame.camera.height_m)
    res = pipe.localize(_textureless(frame), frame.depth, frame.intrinsics, frame=g)
    assert res.estimate is None
    assert res.extra["diagnostics"]["depth_segments"] == 0


def test_config_checks_the_mode(tmp_path):
    path = tmp_path / "p.yaml"
    path.write_text("lines:\n  depth_edges:\n    mode: sometimes\n")
    with pytest.raises(ConfigError, match=r"lines\.depth_edges\.mode"):
        load_config(path)
    path.write_text("lines:\n  depth_edges:\n    window_px: 0\n")
    with pytest.raises(ConfigError, match=r"lines\.depth_edges\.window_px"):
        load_config(path)


def test_a_surface_facing_down_is_not_level():
    # A ceiling 1.5 m above a camera pitched 10 degrees up: level, but facing down (a shelf
    # board's underside seen from below is the same): no tread, so levelness 0.
    gravity = tilted_gravity(-10.0, 0.0)
    depth = plane_depth(-gravity, 1.5)               # the plane (-g).X = 1.5: above the camera
    level, good = levelness(depth, INTR, -gravity, (0, 0, INTR.width, INTR.height), CFG,
                            0.1, 10.0)
    inside = good & np.isfinite(depth)
    assert inside.mean() > 0.2
    assert np.max(level[inside]) < 1e-3
    floor = plane_depth(gravity, 1.5)                # the same plane below: level 1
    level, good = levelness(floor, INTR, -gravity, (0, 0, INTR.width, INTR.height), CFG, 0.1,
                            10.0)
    assert np.median(level[good & np.isfinite(floor)]) > 0.999
