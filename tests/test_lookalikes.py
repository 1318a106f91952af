"""The stair-free look-alikes of the benchmark's hard negative set (data/synth/lookalikes.py):
each kind is drawn, rendered without a staircase in the truth, reproducibly, beside the scene the
seed gives anyway; each shows what makes it a look-alike in depth."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from stairloc.data.synth.lookalikes import LOOKALIKE_KINDS, lookalike_groups
from stairloc.data.synth.raycast import all_boxes
from stairloc.data.synth.render import render_scene
from stairloc.data.synth.scene import SynthConfig, sample_scene
from stairloc.inference.common.errors import ConfigError

CFG = dataclasses.replace(SynthConfig(), distance_m=(2.0, 2.5), lateral_m=(0.0, 0.0),
                          intrinsics={"fx": 191.0, "fy": 191.0, "cx": 160.0, "cy": 120.0,
                                      "width": 320, "height": 240})


@pytest.mark.parametrize("kind", LOOKALIKE_KINDS)
def test_each_kind_renders_as_a_stair_free_frame(kind):
    scene = sample_scene(CFG, 7, with_stairs=False, lookalike=kind)
    assert scene.stair is None and scene.describe()["lookalike"] == kind
    plain = sample_scene(CFG, 7, with_stairs=False)
    # The look-alike comes on top of the scene the seed gives anyway.
    boxes = [g.boxes for g in scene.groups]
    assert boxes[:len(plain.groups)] == [g.boxes for g in plain.groups]
    assert len(boxes) == len(plain.groups) + 1
    assert (scene.light.ambient, scene.light.exposure, scene.dirt) == (
        plain.light.ambient, plain.light.exposure, plain.dirt)
    frame = render_scene(scene)
    assert frame.truth["stair"] is None
    again = render_scene(sample_scene(CFG, 7, with_stairs=False, lookalike=kind))
    np.testing.assert_array_equal(frame.depth, again.depth)
    # Its boxes are in view: the depth differs from the plain scene's.
    other = render_scene(plain)
    assert np.mean(np.abs(np.nan_to_num(frame.depth) - np.nan_to_num(other.depth)) > 0.01) > 0.01


def _top_heights(kind: str, seed: int = 3) -> list[float]:
    groups = lookalike_groups(kind, np.random.default_rng(seed), 2.0, 0.0, "asphalt")
    return sorted({round(float(b.hi[2]), 3) for _, b in all_boxes(groups)})


def test_what_makes_each_a_lookalike():
    assert max(_top_heights("stripes")) <= 0.005                 # paint: no height
    shelf = _top_heights("shelf")
    boards = np.diff([h for h in shelf if h < 1.5])
    assert len(boards) >= 3 and np.ptp(boards) < 2e-3            # regular rise, no run
    assert 0.10 <= _top_heights("kerb")[0] <= 0.15
    assert 0.14 <= _top_heights("single_step")[0] <= 0.20
    assert len(_top_heights("railing")) >= 2
    ramp = lookalike_groups("ramp", np.random.default_rng(3), 2.0, 0.0, "asphalt")[0]
    tilt = np.degrees(np.arccos(ramp.R[:, 2] @ np.array([0.0, 0.0, 1.0])))
    assert 4.0 <= tilt <= 10.0 + 1e-9


def test_bad_requests_are_refused():
    with pytest.raises(ValueError, match="look-alike kind"):
        lookalike_groups("escalator", np.random.default_rng(0), 2.0, 0.0, "asphalt")
    with pytest.raises(ConfigError, match="lookalike"):
        sample_scene(CFG, 1, with_stairs=True, lookalike="bench")
