"""The Python API under generated input (hypothesis): Pipeline.localize with arbitrary depth
arrays, intrinsics, regions and gravity either raises the library's InputError (a
StairlocError) or returns a result whose every number is finite."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stairloc.inference.common.errors import StairlocError
from stairloc.inference.geometry.camera import Intrinsics
from stairloc.inference.geometry.gravity import ground_frame_from_gravity
from stairloc.inference.pipeline import Pipeline

PIPE = Pipeline()
H, W = 48, 64
SPECIALS = st.sampled_from([0.0, -1.0, np.nan, np.inf, -np.inf, 1e-30, 1e30, 65.535])


def _finite(obj) -> bool:
    if isinstance(obj, float):
        return math.isfinite(obj)
    if isinstance(obj, dict):
        return all(_finite(v) for v in obj.values())
    if isinstance(obj, (list, tuple)):
        return all(_finite(v) for v in obj)
    return True


@st.composite
def depths(draw):
    base = draw(st.sampled_from(["plane", "steps", "noise"]))
    v = np.arange(H, dtype=np.float32)[:, None]
    if base == "plane":
        d = np.broadcast_to(50.0 * 0.7 / np.maximum(v - H / 2, 0.5), (H, W)).astype(np.float32)
    elif base == "steps":
        d = np.broadcast_to(1.0 + (v // 6) * 0.3, (H, W)).astype(np.float32)
    else:
        rng = np.random.default_rng(draw(st.integers(0, 10_000)))
        d = rng.uniform(0.2, 8.0, (H, W)).astype(np.float32)
    d = d.copy()
    n = draw(st.integers(0, 40))
    rng = np.random.default_rng(n)
    for _ in range(n):
        d[rng.integers(H), rng.integers(W)] = draw(SPECIALS)
    if draw(st.booleans()):
        d[draw(st.integers(0, H - 1)):, :] = draw(SPECIALS)
    return d


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(depth=depths(),
       fx=st.floats(1.0, 5000.0), cx=st.floats(-64.0, 128.0),
       gravity=st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1)),
       height=st.one_of(st.none(), st.floats(0.05, 3.0)),
       roi=st.one_of(st.none(), st.tuples(st.integers(-5, 70), st.integers(-5, 50),
                                          st.integers(-5, 70), st.integers(-5, 50))),
       mode=st.sampled_from(["fallback", "always", "never"]))
def test_localize_raises_a_stairloc_error_or_returns_finite_numbers(depth, fx, cx, gravity,
                                                                    height, roi, mode):
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 255, (H, W, 3), dtype=np.uint8)
    intr = Intrinsics(fx, fx, cx, H / 2, W, H)
    cfg = PIPE.config
    PIPE.config = dataclasses.replace(cfg, lines=dataclasses.replace(
        cfg.lines, depth_edges=dataclasses.replace(cfg.lines.depth_edges, mode=mode)))
    try:
        frame = ground_frame_from_gravity(np.asarray(gravity), height)
        result = PIPE.localize(rgb, depth, intr, frame=frame, roi=roi)
    except StairlocError:
        return
    finally:
        PIPE.config = cfg
    if result.estimate is not None:
        assert _finite(dataclasses.asdict(result.estimate))
    assert _finite(result.to_json()) and _finite(result.timings_ms)
