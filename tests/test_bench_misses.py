"""The localization benchmark names the stage that lost each missed frame."""

from __future__ import annotations

import numpy as np
import pytest

from stairloc.benchmarks.localization import OFF_TARGET, FrameScore, miss_stage, misses


def test_pipeline_reasons_map_to_their_stage():
    assert miss_stage("the detector found no staircase") == "detector: no box"
    assert miss_stage("the detector found no staircase, and the floor edge that depth shows "
                      "was not confirmed as a descending flight's brink") == \
        "brink proposal not confirmed"
    assert miss_stage("the detector found no staircase, and the steps that depth shows were "
                      "not confirmed as an ascending flight") == "rise proposal not confirmed"
    assert miss_stage("only 2 nosing(s) with a consistent rise and run (need 3) and no brink "
                      "with a drop behind it") == "step model: too few nosings"
    assert miss_stage("no segment gave a horizontal 3D line (3 depth)") == \
        "depth: no horizontal 3D line"
    assert miss_stage("47% of the depth between the nosings lies beyond them (shelves or an "
                      "open frame, not steps)") == "see-through: depth beyond nosings"
    assert miss_stage("something new") == "something new" and miss_stage(None) == "unknown"


def test_misses_are_tallied_most_frequent_first():
    def score(detected, miss):
        return FrameScore(detected, detected, None, None, np.zeros(3) if detected else None,
                          None, None, None, None, 1.0, miss)

    tally = misses([score(True, None), score(False, "detector: no box"),
                    score(False, OFF_TARGET), score(False, OFF_TARGET)])
    assert list(tally.items()) == [(OFF_TARGET, 2), ("detector: no box", 1)]


def test_a_staircase_wholly_out_of_view_is_neither_found_nor_missed():
    # A camera a metre from a descending flight's brink, level: no nosing in the image. Such a
    # frame shows no staircase; it is counted apart (and a report there on its own).
    from stairloc.benchmarks.localization import overall, summarize

    def score(detected, miss, in_view=True, reported=None):
        return FrameScore(detected, detected if reported is None else reported, True, None,
                          np.zeros(3) if detected else None, 0.0, None, None, None, 1.0, miss,
                          in_view=in_view)

    scores = [score(True, None), score(False, "detector: no box"),
              score(False, None, in_view=False), score(False, None, in_view=False, reported=True)]
    o = overall(scores)
    assert (o["frames"], o["detected"], o["detection_rate"]) == (2, 1, 0.5)
    assert (o["out_of_view"], o["reported_out_of_view"]) == (2, 1)
    assert o["misses"] == {"detector: no box": 1}
    c = summarize("1m-front", "indoor", "down", "level", scores)
    assert (c["frames"], c["detected"], c["out_of_view"]) == (2, 1, 2)
    assert c["ms_per_frame"] == 1.0                         # every frame was run and timed
    # Every frame is in the record in render order, out-of-view ones too, errors as measured.
    assert [f["detected"] for f in c["per_frame"]] == [True, False, False, False]
    assert [f["in_view"] for f in c["per_frame"]] == [True, True, False, False]
    assert c["per_frame"][0]["first_step_err_m"] == [0.0, 0.0, 0.0]
    assert c["per_frame"][1]["miss"] == "detector: no box"
    assert c["per_frame"][1]["first_step_err_m"] is None


def test_the_first_step_error_is_split_along_the_nosing_and_off_it():
    from stairloc.benchmarks.localization import overall

    def score(err, along):
        return FrameScore(True, True, True, None, np.asarray(err, dtype=float), 0.0, None, None,
                          None, 1.0, first_along=along)

    # 30 cm to the side along a nosing that runs along camera x, 4 cm short of it; and a
    # frame 3 cm off the edge alone.
    o = overall([score([-0.30, 0.0, -0.04], -0.30), score([0.0, 0.03, 0.0], 0.0)])
    assert o["first_step_along_p90_cm"] == pytest.approx(27.0)      # of 0 and 30 cm
    assert o["first_step_off_nosing_median_cm"] == pytest.approx(3.5)  # of 4 and 3 cm
    assert o["first_step_err_p90_cm"] == pytest.approx(27.54, abs=0.01)  # of 30.27 and 3
