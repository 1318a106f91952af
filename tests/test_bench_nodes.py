"""stairloc bench nodes: its scoring of fused nodes against a flight's truth (world frame, z up,
metres, degrees), on estimates made from known poses, and the command's argument checks."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_stair_nodes import pose, seen_from

from stairloc.benchmarks.nodes import format_table, score_nodes, summarize
from stairloc.cli import main

TRUTH = {"direction": "up", "first_step_w_m": [0.3, 3.0, 0.17], "yaw_deg": 12.0,
         "rise_m": 0.17, "run_m": 0.28}


def _frames(n, offset=(0.0, 0.0, 0.0), miss=()):
    """n frames walking towards the flight; the estimates ``offset`` (world) off the truth,
    frames in ``miss`` without one."""
    out = []
    for k in range(n):
        T = pose([0.1 * k, 0.15 * k, 0.7], math.radians(90 + 3 * k))
        first = np.add(TRUTH["first_step_w_m"], offset)
        est = None if k in miss else seen_from(T, first, TRUTH["yaw_deg"])
        out.append((0.1 * k, est, T))
    return out


def test_a_node_is_scored_across_along_and_in_height_of_the_true_nosing():
    yaw = math.radians(TRUTH["yaw_deg"])
    along, across = np.array([math.cos(yaw), math.sin(yaw), 0]), np.array(
        [-math.sin(yaw), math.cos(yaw), 0])
    row = score_nodes(_frames(6, 0.04 * along + 0.01 * across + [0, 0, -0.02], miss={0, 1}),
                      TRUTH)
    assert row["one_node"] and row["direction_ok"] and row["frames_localized"] == 4
    assert row["along_cm"] == pytest.approx(4.0, abs=1e-6)
    assert row["across_cm"] == pytest.approx(1.0, abs=1e-6)
    assert row["height_cm"] == pytest.approx(-2.0, abs=1e-6)
    assert row["yaw_err_deg"] == pytest.approx(0.0, abs=1e-6)
    assert row["rise_err_mm"] == pytest.approx(0.0, abs=1e-6)
    # Localized from frame 2; the tracker confirms after 3 observations: at frame 4.
    assert row["frames_to_node"] == 2


def test_no_node_or_two_nodes_is_not_one_node_and_the_summary_says_so():
    none = score_nodes(_frames(5, miss=set(range(5))), TRUTH)
    assert none["nodes"] == 0 and not none["one_node"] and "along_cm" not in none
    two = score_nodes(_frames(4) + [(1.0 + t, e, T) for t, e, T in
                                    _frames(4, offset=(3.0, 0.0, 0.0))], TRUTH)
    assert two["nodes"] == 2 and not two["one_node"]
    good = score_nodes(_frames(5), TRUTH)
    rows = [{"kind": "approach", "dropped": 0.0, **r} for r in (none, two, good)]
    (entry,) = [e for e in summarize(rows) if e["kind"] == "approach"]
    assert entry["sequences"] == 3 and entry["one_node"] == 1 and entry["direction_ok"] == 1


@pytest.mark.parametrize("args, message", [
    (["--drop", "1.0"], "--drop: expected a share in [0, 1)"),
    (["--seeds", "0"], "--seeds"),
])
def test_bad_arguments_are_one_line(capsys, args, message):
    assert main(["bench", "nodes", *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]


def test_in_a_stair_free_sequence_any_node_is_false():
    clean = score_nodes(_frames(5, miss=set(range(5))), None)
    assert clean["no_node"] and clean["nodes"] == 0 and clean["one_node"] is None
    fooled = score_nodes(_frames(4), None)                  # four frames agree on a "stair"
    assert not fooled["no_node"] and fooled["frames_localized"] == 4
    once = score_nodes(_frames(4, miss={1, 2, 3}), None)    # one wrong frame: never a node
    assert once["no_node"] and once["frames_localized"] == 1
    (entry,) = summarize([{"kind": "corridor", "dropped": 0.0, **r}
                          for r in (clean, fooled, once)])
    assert (entry["no_node"], entry["false_frames"], entry["frames"]) == (2, 5, 13)


def test_a_corridor_sequence_has_no_stair_in_its_truth(tmp_path, capsys):
    import json

    seq = tmp_path / "cor"
    assert main(["synth", "--sequence", "corridor", "--out", str(seq), "--n", "2"]) == 0
    assert "the flight: none (stair-free)" in capsys.readouterr().out
    truth = json.loads((seq / "truth.json").read_text())
    assert truth["stairs"] == [] and truth["kind"] == "corridor"
    assert len(list((seq / "rgb").iterdir())) == 2 and (seq / "poses.txt").is_file()


def test_a_turn_sequence_turns_on_the_spot_past_the_flight(tmp_path):
    from stairloc.data.synth.sequence import write_sequence
    from stairloc.inference.sequence import FolderSequence

    truth = write_sequence(tmp_path / "turn", "turn", 5, seed=0)
    assert truth["kind"] == "turn" and [s["direction"] for s in truth["stairs"]] == ["up"]
    frames = list(FolderSequence(tmp_path / "turn"))
    yaws = [math.degrees(math.atan2(f.world_T_camera[1, 2], f.world_T_camera[0, 2]))
            for f in frames]                  # the optical axis' heading, world frame
    assert np.all(np.diff(yaws) < 0) and yaws[0] - yaws[-1] == pytest.approx(100.0, abs=1.0)
    # The camera stays within 0.15 m of the axis it turns about (0, -0.15 m).
    centre = np.array([0.0, -0.15])
    r = [np.linalg.norm(f.world_T_camera[:2, 3] - centre) for f in frames]
    np.testing.assert_allclose(r, 0.15, atol=1e-6)


def test_a_climb_is_one_node_with_both_ends_going_down_at_the_end(tmp_path):
    """Up to a flight's foot, then from its landing looking back: the lowest nosing and the
    brink of one flight fuse into one node, told "down" from the landing; each frame's camera
    height is above the floor it stands on (truth's floor_z)."""
    from stairloc.benchmarks.nodes import _localize_all
    from stairloc.data.synth.sequence import write_sequence
    from stairloc.inference.pipeline import Pipeline
    from stairloc.inference.sequence import FolderSequence

    truth = write_sequence(tmp_path / "climb", "climb", 12, seed=0)
    flight = truth["stairs"][0]
    assert truth["floor_z"][:6] == [0.0] * 6
    assert truth["floor_z"][6:] == pytest.approx([6 * 0.17] * 6)
    assert flight["direction"] == "up" and flight["direction_last_seen"] == "down"
    frames = list(FolderSequence(tmp_path / "climb"))
    # The last frames stand on the landing, beyond the brink, looking back down the run.
    assert all(f.world_T_camera[2, 3] == pytest.approx(6 * 0.17 + 0.7) for f in frames[6:])
    observed = _localize_all(Pipeline.open(), FolderSequence(tmp_path / "climb"),
                             truth["floor_z"])
    row = score_nodes(observed, flight)
    assert row["one_node"] and row["direction_ok"] and row["both_ends"]
    # The other end is held to the first step's bounds (the stair-nodes issue): 2 cm across
    # the nosing and in height, 10 cm along it (frames see part of the brink). At fp32 one
    # landing frame takes three 5-10 cm pieces for the flight since the ground-angle RANSAC
    # counts depth samples: this end moved 0.1 -> 3.9 cm along it, 0.06 cm across.
    assert abs(row["other_end_across_cm"]) < 2.0 and abs(row["other_end_height_cm"]) < 2.0
    assert abs(row["other_end_along_cm"]) < 10.0
    assert abs(row["across_cm"]) < 2.0 and abs(row["height_cm"]) < 2.0


def test_a_node_that_never_saw_the_first_end_is_not_scored_against_it():
    """A climb whose kept frames all look down from the landing: the node knows the top end
    only, and the truth's first step is the bottom one. Scoring the top against it would read
    the flight's length as an error (a stereo climb at 60 % dropped: 124 cm 'across')."""
    top = np.add(TRUTH["first_step_w_m"], [0.0, 1.4, 0.85])
    frames = [(0.1 * k, seen_from(T, top, TRUTH["yaw_deg"], direction="down"), T)
              for k, (_, _, T) in enumerate(_frames(5))]
    row = score_nodes(frames, TRUTH)
    assert row["one_node"] and row["first_end_seen"] is False
    assert row["along_cm"] is None and row["across_cm"] is None and row["height_cm"] is None
    seen = score_nodes(_frames(5), TRUTH)
    assert seen["first_end_seen"] is True and seen["across_cm"] == pytest.approx(0.0, abs=1e-6)
    rows = [{"kind": "climb", "dropped": 0.6, **r} for r in (row, seen)]
    (entry,) = [e for e in summarize(rows) if e["kind"] == "climb"]
    assert entry["one_node"] == 2 and entry["first_end_seen"] == 1
    assert entry["across_cm"]["max"] == pytest.approx(0.0, abs=1e-6)
    table = format_table({"summary": summarize(rows), "seeds": 2, "frames_per_sequence": 5,
                          "sensor": "exact"})
    assert "| climb: the first end | 60% | never seen in 1/2" in table
