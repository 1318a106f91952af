"""The demo's top-view plot puts truth and estimate where their camera-frame x, z say."""

from __future__ import annotations

import numpy as np
import pytest

from stairloc.cli.demo_scenes import _COLOURS, top_view


def test_top_view_draws_points_at_their_ground_position():
    rows = [{"scene": "a", "truth": {"first_step_m": [1.0, 0.5, 2.0], "yaw_deg": 0.0,
                                     "width_m": 1.0},
             "estimate": {"first_step_m": [1.0, 0.5, 2.0], "yaw_deg": 0.0}}]
    img = top_view(rows, size=640, extent_m=6.0)
    scale = 600 / 6.0
    u, v = int(320 + 1.0 * scale), int(620 - 2.0 * scale)
    colour = np.array(_COLOURS[0])
    assert np.abs(img[v, u].astype(int) - colour).max() < 40        # the dot
    assert np.abs(img[v, u + 40].astype(int) - colour).max() < 40   # the nosing, along x
    assert np.abs(img[v - 40, u].astype(int) - 255).max() < 40      # nothing 0.4 m behind
    # a missing estimate draws only the truth, and nothing fails
    rows[0]["estimate"] = {"first_step_m": None, "yaw_deg": None}
    assert top_view(rows).shape == (640, 640, 3)


@pytest.mark.slow
def test_demo_localizes_every_scene_at_every_precision_of_the_default_bundle(tmp_path):
    """``make demo``'s five scenes, found with the right direction at fp32 and int8 alike."""
    from stairloc.benchmarks.latency import bundle_precisions
    from stairloc.cli.demo_scenes import DEMO_SCENES, run_demo
    from stairloc.inference.bundle import default_bundle
    from stairloc.inference.pipeline import Pipeline

    bundle = default_bundle()
    if bundle is None:
        pytest.skip("this checkout has no default bundle (make models)")
    for precision in bundle_precisions(bundle):
        rows = run_demo(tmp_path / precision, Pipeline.open(precision=precision))
        assert len(rows) == len(DEMO_SCENES) == 5
        for r in rows:
            assert r["estimate"]["detected"], (precision, r["scene"], r["estimate"]["reason"])
            assert r["estimate"]["direction"] == r["truth"]["direction"], (precision, r["scene"])
