"""The stream runner overlaps the stages of consecutive frames and gives what localize gives."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest

from stairloc.data.synth.render import render_scene
from stairloc.data.synth.scene import load_synth_config, sample_scene
from stairloc.inference.common.errors import InputError
from stairloc.inference.lines.base import Segments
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
    def pipeline_alone(frame):
        return Pipeline().localize(*frame)

    rgb, depth, intr = frames[0]
    bad = (rgb, np.zeros_like(depth), intr)  # no valid depth anywhere
    results = localize_stream(Pipeline(), [frames[0], bad, frames[1]])
    first = next(results)
    assert first.detected == pipeline_alone(frames[0]).detected
    assert len(first.segments) > 0
    with pytest.raises(InputError, match="no pixel has a valid depth"):
        next(results)


def test_stream_rejects_a_bad_in_flight(frames):
    with pytest.raises(ValueError, match="in_flight"):
        list(localize_stream(Pipeline(), frames, in_flight=0))


class _SplitLines:
    """A line backend in parts (as M-LSD runs): LSD on a 2x-downscaled crop as the "network",
    recording which thread runs each part."""

    name = "split-lsd"
    last_net_ms = 0.0

    def __init__(self) -> None:
        from stairloc.inference.lines.lsd import LSDLineDetector

        self.lsd, self.threads = LSDLineDetector(), {"prepare": set(), "raw": set(),
                                                      "decode": set()}

    def _seen(self, part: str) -> None:
        import threading

        self.threads[part].add(threading.current_thread().name.split("_")[0])

    def prepare(self, rgb):
        self._seen("prepare")
        h, w = rgb.shape[:2]
        return cv2.resize(rgb, (w // 2, h // 2)), (w, h)

    def raw(self, x):
        self._seen("raw")
        return self.lsd.detect(x)

    def decode(self, raw, size):
        self._seen("decode")
        return Segments(raw.xyxy * 2.0, raw.scores)

    def detect(self, rgb):  # the same, in one call
        x, size = self.prepare(rgb)
        return self.decode(self.raw(x), size)


def test_a_line_backend_in_parts_runs_only_its_network_in_the_line_thread(frames):
    lines = _SplitLines()
    pipeline = Pipeline(lines=lines)
    whole = Pipeline()
    whole.lines = type("Whole", (), {"name": "whole", "last_net_ms": 0.0,
                                     "detect": lines.detect})()
    expected = [whole.localize(*f) for f in frames]
    lines.threads = {k: set() for k in lines.threads}
    got = list(localize_stream(pipeline, frames))
    assert sum(r.detected for r in got) >= 1
    for e, g in zip(expected, got, strict=True):
        assert g.detected == e.detected and len(g.segments) == len(e.segments) > 0
        np.testing.assert_array_equal(g.segments.xyxy, e.segments.xyxy)
        assert g.timings_ms["lines"] > 0 and g.net_ms["lines"] <= g.timings_ms["lines"]
    assert lines.threads == {"prepare": {"stairloc-detector"}, "raw": {"stairloc-lines"},
                             "decode": {"MainThread"}}


def test_whole_image_on_miss_runs_every_stage_where_the_detector_finds_nothing(frames):
    """The latency benchmark's worst case, as a pipeline option: no region from the detector,
    and still the lines and the geometry over the whole image."""
    from stairloc.inference.detector import Detections

    class Blind:
        names = ("stair",)
        last_net_ms = 0.0

        def detect(self, rgb):
            return Detections(np.zeros((0, 4)), np.zeros(0), np.zeros(0, int))

    base = Pipeline().config
    assert not base.detector.whole_image_on_miss                       # off by default
    cfg = dataclasses.replace(base, brink=dataclasses.replace(base.brink, enabled=False),
                              rise=dataclasses.replace(base.rise, enabled=False))
    plain = Pipeline(cfg, detector=Blind())
    missed = plain.localize(*frames[0])
    assert not missed.detected and missed.reason == "the detector found no staircase"
    assert len(missed.segments) == 0
    plain.config = dataclasses.replace(cfg, detector=dataclasses.replace(
        cfg.detector, whole_image_on_miss=True))
    everything = plain.localize(*frames[0])
    h, w = frames[0][1].shape
    assert everything.roi == (0, 0, w, h) and len(everything.segments) > 0
    assert everything.detection == {"source": "whole-image"}
    assert everything.reason != "the detector found no staircase"
    assert everything.timings_ms["geometry"] > 0
