"""The stream runner overlaps the stages of consecutive frames and gives what localize gives."""

from __future__ import annotations

import numpy as np
import pytest

from stairloc.data.synth.render import render_scene
from stairloc.data.synth.scene import load_synth_config, sample_scene
from stairloc.inference.errors import InputError
from stairloc.inference.pipeline import Pipeline
from stairloc.inference.stream import localize_stream


@pytest.fixture(scope="module")
def frames():
    cfg = load_synth_config("indoor")
    out = []
    for seed in (1, 2, 3, 4):
        f = render_scene(sample_scene(cfg, seed))
        out.append((f.rgb, f.depth, f.intrinsics))
    return out


@pytest.mark.parametrize("in_flight", [1, 3])
def test_stream_gives_the_sequential_results_in_order(frames, in_flight):
    pipeline = Pipeline()
    expected = [pipeline.localize(*f) for f in frames]
    got = list(localize_stream(pipeline, frames, in_flight=in_flight))
    assert len(got) == len(frames)
    assert sum(r.detected for r in expected) >= 2  # the scenes have stairs to find
    for e, g in zip(expected, got, strict=True):
        assert g.detected == e.detected and g.reason == e.reason
        np.testing.assert_array_equal(g.segments.xyxy, e.segments.xyxy)
        if e.estimate is not None:
            np.testing.assert_allclose(g.estimate.position_m, e.estimate.position_m)
            assert g.estimate.yaw_deg == pytest.approx(e.estimate.yaw_deg)
        assert g.timings_ms["latency"] >= g.timings_ms["lines"] + g.timings_ms["geometry"]


def test_stream_raises_a_bad_frame_in_its_turn(frames):
    rgb, depth, intr = frames[0]
    bad = (rgb, np.zeros_like(depth), intr)  # no valid depth anywhere
    results = localize_stream(Pipeline(), [frames[0], bad, frames[1]])
    assert next(results).segments is not None
    with pytest.raises(InputError, match="no pixel has a valid depth"):
        next(results)


def test_stream_rejects_a_bad_in_flight(frames):
    with pytest.raises(ValueError, match="in_flight"):
        list(localize_stream(Pipeline(), frames, in_flight=0))
