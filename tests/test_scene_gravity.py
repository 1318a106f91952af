"""Gravity from the scene's planes: analytic depth images of floors and walls seen by a camera at
any pitch and roll (hypothesis), the cases it must refuse to trust, the pipeline's use of it,
and the real Kinect frames in ../shared (skipped without them)."""

from __future__ import annotations

import json
import logging
import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from stairloc.inference.common.errors import ConfigError
from stairloc.inference.config import load_config
from stairloc.inference.geometry.camera import Intrinsics
from stairloc.inference.geometry.gravity import ground_frame_from_gravity
from stairloc.inference.geometry.scene_gravity import SceneGravityConfig, estimate_scene_gravity
from stairloc.inference.pipeline import Pipeline

from conftest import SHARED

INTR = Intrinsics(380.0, 380.0, 319.5, 239.5, 640, 480)
KINECT = SHARED / "datasets" / "real-rgbd" / "kinect2-lab-stairs"


def tilted_gravity(pitch_down_deg: float, roll_deg: float) -> np.ndarray:
    """Gravity (down) in the camera frame of a camera pitched down, then rolled."""
    p, r = math.radians(pitch_down_deg), math.radians(roll_deg)
    g = np.array([0.0, math.cos(p), math.sin(p)])       # pitched down: gravity gains +z
    c, s = math.cos(r), math.sin(r)                      # roll about the optical axis
    return np.array([c * g[0] - s * g[1], s * g[0] + c * g[1], g[2]])


def planes_depth(gravity: np.ndarray, height_m: float, wall_m: float | None,
                 side_wall_m: float | None = None, noise: float = 0.002, seed: int = 0,
                 intr: Intrinsics = INTR, shares: dict | None = None) -> np.ndarray:
    """z-depth (metres) of a floor ``height_m`` below the camera, a wall ``wall_m`` ahead and a
    wall ``side_wall_m`` to the right (ground frame), with noise growing as z^2; 0 = no
    return (beyond 10 m). ``shares`` gets the share of the image each plane fills."""
    R = ground_frame_from_gravity(gravity).R
    v, u = np.indices((intr.height, intr.width), dtype=np.float64)
    rays = np.stack(((u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy, np.ones_like(u)), -1)
    g = rays @ R                                          # ray directions in the ground frame
    t = np.full(u.shape, np.inf)
    label = np.full(u.shape, -1)
    for k, (axis, dist) in enumerate(((1, height_m), (2, wall_m), (0, side_wall_m))):
        if dist is None:
            continue
        with np.errstate(divide="ignore", invalid="ignore"):
            hit = dist / g[..., axis]
        nearer = (hit > 0) & (hit < t)
        t, label = np.where(nearer, hit, t), np.where(nearer, k, label)
    z = np.where(t < 10.0, t, 0.0)
    if shares is not None:
        shares.update({name: float(np.mean((label == k) & (z > 0)))
                       for k, name in enumerate(("floor", "wall", "side"))})
    rng = np.random.default_rng(seed)
    return np.where(z > 0, z + rng.normal(0.0, 1.0, z.shape) * noise * z ** 2, 0.0)


def angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    a, b = np.asarray(a) / np.linalg.norm(a), np.asarray(b) / np.linalg.norm(b)
    return math.degrees(math.acos(min(1.0, float(a @ b))))


@settings(max_examples=25, deadline=None)
@given(pitch=st.floats(-10.0, 50.0), roll=st.floats(-12.0, 12.0), height=st.floats(0.3, 1.6),
       wall=st.one_of(st.none(), st.floats(1.5, 6.0)), seed=st.integers(0, 1000))
def test_floor_and_wall_give_gravity_within_half_a_degree(pitch, roll, height, wall, seed):
    g = tilted_gravity(pitch, roll)
    shares: dict[str, float] = {}
    depth = planes_depth(g, height, wall, seed=seed, shares=shares)
    assume(shares["floor"] >= 0.05)   # a wall right ahead may hide the floor
    est = estimate_scene_gravity(depth, INTR, SceneGravityConfig())
    assert est is not None and angle_deg(est.gravity, g) < 0.5
    if shares["wall"] >= 0.05 or abs(pitch) + abs(roll) < 25:   # else one steep plane alone
        assert est.trusted(3.0) and est.std_deg >= 1.0   # the systematic part is in the std


def test_a_level_camera_close_to_a_wall_still_takes_the_floor_for_the_floor():
    g = tilted_gravity(0.0, 3.0)
    depth = planes_depth(g, 0.5, 1.2, side_wall_m=0.8)   # mostly wall in view
    est = estimate_scene_gravity(depth, INTR, SceneGravityConfig())
    assert angle_deg(est.gravity, g) < 1.0 and est.trusted(3.0)


def test_what_cannot_be_told_is_not_trusted():
    cfg = SceneGravityConfig()
    # A level camera facing a wall, no floor in view: no plane faces up.
    only_wall = planes_depth(tilted_gravity(0.0, 0.0), 50.0, 2.0)
    est = estimate_scene_gravity(only_wall, INTR, cfg)
    assert est is None or not est.trusted(cfg.max_std_deg)
    # Pitched up 40 degrees at a wall: the wall alone looks like a floor seen pitched 50 down.
    est = estimate_scene_gravity(planes_depth(tilted_gravity(-40.0, 0.0), 50.0, 2.0), INTR, cfg)
    assert est is not None and not est.trusted(cfg.max_std_deg)
    # No depth at all.
    assert estimate_scene_gravity(np.zeros((480, 640)), INTR, cfg) is None


def _frame(pitch: float, wall: float | None = 2.5):
    g = tilted_gravity(pitch, 0.0)
    depth = planes_depth(g, 0.8, wall).astype(np.float32)
    rgb = np.full((480, 640, 3), 128, np.uint8)
    return rgb, depth, g


def test_pipeline_uses_the_scene_gravity_when_none_is_given():
    rgb, depth, g = _frame(25.0)
    r = Pipeline.from_files().localize(rgb, depth, INTR, roi=(0, 0, 640, 480))
    rec = r.to_json()
    assert rec["gravity_source"] == "scene" and angle_deg(rec["gravity_camera"], g) < 1.0


def test_untrusted_gravity_is_assumed_and_gives_no_direction(caplog):
    from stairloc.data.synth.render import render
    from stairloc.data.synth.staircase import StairSpec

    f = render(StairSpec("up", origin_xy=(0.0, 2.0)))
    pipeline = Pipeline.from_files()
    found = pipeline.localize(f.rgb, f.depth, f.intrinsics)
    assert found.detected and found.estimate.direction == "up"
    assert found.to_json()["gravity_source"] == "scene"
    # The same frame with a config that trusts no scene estimate: camera +y is assumed, said so,
    # and the direction is withheld (a level render: the +y guess happens to be right).
    strict = Pipeline(load_config().__class__(gravity=SceneGravityConfig(max_std_deg=0.5)))
    with caplog.at_level(logging.WARNING):
        r = strict.localize(f.rgb, f.depth, f.intrinsics)
    rec = r.to_json()
    assert rec["gravity_source"] == "assumed" and rec["gravity_camera"] == [0.0, 1.0, 0.0]
    assert r.detected and rec["direction"] == "ambiguous"
    assert rec["direction_from_height"] is None and rec["direction_from_trend"] is None
    assert "no direction reported" in caplog.text


def test_a_given_gravity_far_from_the_scene_is_kept_with_a_warning(caplog):
    rgb, depth, _ = _frame(20.0)
    wrong = ground_frame_from_gravity(tilted_gravity(-10.0, 0.0))   # 30 degrees off
    with caplog.at_level(logging.WARNING):
        r = Pipeline.from_files().localize(rgb, depth, INTR, frame=wrong, roi=(0, 0, 640, 480))
    rec = r.to_json()
    assert rec["gravity_source"] == "given"
    assert angle_deg(rec["gravity_camera"], wrong.gravity) < 1e-3   # JSON rounds to 6 digits
    assert "30 deg from the scene's" in caplog.text
    caplog.clear()
    upside_down = ground_frame_from_gravity(-tilted_gravity(20.0, 0.0))   # cos = -1 exactly
    with caplog.at_level(logging.WARNING):
        Pipeline.from_files().localize(rgb, depth, INTR, frame=upside_down, roi=(0, 0, 640, 480))
    assert "180 deg from the scene's" in caplog.text
    caplog.clear()
    near = ground_frame_from_gravity(tilted_gravity(25.0, 0.0))      # 5 degrees off: quiet
    with caplog.at_level(logging.WARNING):
        Pipeline.from_files().localize(rgb, depth, INTR, frame=near, roi=(0, 0, 640, 480))
    assert "from the scene's" not in caplog.text


@pytest.mark.parametrize("yaml_text, message", [
    ("gravity:\n  prior_cone_deg: 120\n",
     "gravity.prior_cone_deg: expected a finite number > 0 and <= 90"),
    ("gravity:\n  inlier_deg: 0\n", "gravity.inlier_deg: expected a finite number > 0"),
    ("gravity:\n  from_scene: maybe\n", "gravity.from_scene: expected true or false"),
])
def test_bad_gravity_config_is_one_line(tmp_path, yaml_text, message):
    path = tmp_path / "p.yaml"
    path.write_text(yaml_text)
    with pytest.raises(ConfigError, match=message):
        load_config(path)


def _kinect(frame: str):
    if not KINECT.is_dir():
        pytest.skip(f"{KINECT} is absent (the shared real RGB-D frames)")
    from stairloc.inference.frames import read_depth, read_intrinsics, read_rgb

    gravity = np.array([float(v) for v in
                        (KINECT / f"{frame}_gravity.txt").read_text().split(",")])
    return (read_rgb(KINECT / f"{frame}_rgb.png"), read_depth(KINECT / f"{frame}_depth.png"),
            read_intrinsics(KINECT / "intrinsics.yaml"), gravity)


def test_real_kinect_frames_without_gravity():
    """Frame 0001 (ascending, camera pitched 27 deg): gravity from the scene; frame 0000
    (looking 76 deg down at two steps): never a descending flight. Their treads and nosings
    are 2.5 deg off the IMU's horizontal, so the scene estimate is 3.0 deg from the IMU there."""
    rgb, depth, intr, imu = _kinect("0001")
    rec = Pipeline.open().localize(rgb, depth, intr).to_json()
    assert rec["gravity_source"] == "scene" and angle_deg(rec["gravity_camera"], imu) < 3.5
    assert rec["detected"] and rec["direction"] == "up"
    assert 0.08 <= rec["rise_m"] <= 0.115, json.dumps(rec)[:300]   # 0.21 with camera +y
    rgb, depth, intr, imu = _kinect("0000")
    rec = Pipeline.open().localize(rgb, depth, intr).to_json()
    assert rec["gravity_source"] == "scene" and angle_deg(rec["gravity_camera"], imu) < 2.0
    assert rec["direction"] != "down"
