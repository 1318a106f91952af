"""The demo's top-view plot puts truth and estimate where their camera-frame x, z say."""

from __future__ import annotations

import numpy as np
import pytest

from stairloc.cli.demo_scenes import top_view
from stairloc.inference.top_view import STAIR_COLOURS


def test_top_view_draws_points_at_their_ground_position():
    rows = [{"scene": "a", "truth": {"first_step_m": [1.0, 0.5, 2.0], "yaw_deg": 0.0,
                                     "width_m": 1.0},
             "estimate": {"first_step_m": [1.0, 0.5, 2.0], "yaw_deg": 0.0}}]
    img = top_view(rows, panel_px=320)
    # One panel, 3 m deep (the stair at 2 m and a metre beyond), the camera at its bottom middle.
    scale = (320 - 40) / 3.0
    u, v = int(round(160 + 1.0 * scale)), int(round(300 - 2.0 * scale))
    colour = np.array(STAIR_COLOURS[0])
    assert np.abs(img[v + 3, u].astype(int) - colour).max() < 40     # the estimate's dot
    assert np.abs(img[v + 2, u + 40].astype(int) - colour).max() < 40  # its nosing, along x
    assert np.abs(img[v, u + 40].astype(int) - 40).max() < 40        # the truth line on it
    assert np.abs(img[v - 37, u].astype(int) - 255).max() < 40       # nothing 0.4 m behind
    # The legend is a panel beside the plot: the plot keeps its size, and no legend pixel
    # lies on it (the metre ticks at its left edge stay visible).
    assert img.shape == (320, 550, 3)
    assert (img[:, 320:] < 60).all(axis=2).any()                    # dark legend panel
    assert not (img[:, :320] < 60).all(axis=2)[:, :40].any()        # nothing dark on the ticks
    # a missing estimate draws only the truth, and nothing fails
    rows[0]["estimate"] = {"first_step_m": None, "yaw_deg": None}
    assert top_view(rows).shape == (320, 550, 3)


def test_top_view_scenes_at_one_place_stay_visible():
    """Two scenes whose estimates coincide: the thin truth of each is drawn over the thick
    estimates, so both colours remain on the plot."""
    from stairloc.inference.top_view import TopViewStair, draw_top_view

    a = STAIR_COLOURS[0]
    b = STAIR_COLOURS[1]
    stairs = [TopViewStair("a", (0.0, 2.0), 0.0, 1.0, a),
              TopViewStair("b", (0.0, 2.0), 0.0, 1.0, b),
              TopViewStair("a", (0.0, 2.05), 0.0, 1.0, a, truth=True),
              TopViewStair("b", (0.0, 1.95), 0.0, 1.0, b, truth=True)]
    img = draw_top_view(stairs, extent_m=4.0)[:, :640].astype(int)
    for colour in (a, b):
        assert (np.abs(img - np.array(colour)).max(axis=2) < 30).sum() > 40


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
