"""Sequence folders with TUM poses, synthetic sequences with exact poses, and stairloc nodes:
frames localized, fused into one node per flight at its true place in the world."""

from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest
import yaml

from stairloc.cli import main
from stairloc.inference.common.errors import InputError
from stairloc.inference.config import PipelineConfig
from stairloc.inference.sequence import FolderSequence, read_tum_poses

from conftest import one_line_error


def _folder(root, stems, poses_text=None):
    (root / "rgb").mkdir(parents=True)
    (root / "depth").mkdir()
    for s in stems:
        cv2.imwrite(str(root / "rgb" / f"{s}.png"), np.full((8, 10, 3), 100, np.uint8))
        cv2.imwrite(str(root / "depth" / f"{s}.png"), np.full((8, 10), 1500, np.uint16))
    (root / "intrinsics.yaml").write_text(yaml.safe_dump(
        {"fx": 10.0, "fy": 10.0, "cx": 5.0, "cy": 4.0, "width": 10, "height": 8}))
    if poses_text is not None:
        (root / "poses.txt").write_text(poses_text)
    return root


def test_frames_get_the_pose_nearest_in_time_within_20_ms(tmp_path):
    poses = ("# t tx ty tz qx qy qz qw\n"
             "1.000 1 2 3 0 0 0 1\n1.105 4 5 6 0 0 0 1\n1.300 7 8 9 0 0 0 1\n")
    seq = FolderSequence(_folder(tmp_path / "s", ["1.010", "1.100", "1.200"], poses))
    frames = list(seq)
    assert [f.stem for f in frames] == ["1.010", "1.100", "1.200"]
    np.testing.assert_allclose(frames[0].world_T_camera[:3, 3], [1, 2, 3])   # 10 ms
    np.testing.assert_allclose(frames[1].world_T_camera[:3, 3], [4, 5, 6])   # 5 ms
    assert frames[2].world_T_camera is None                                  # 100 ms off
    assert frames[0].depth[0, 0] == pytest.approx(1.5)


def test_stems_that_are_not_times_take_the_poses_in_order(tmp_path):
    poses = "5.0 1 0 0 0 0 0 1\n6.0 2 0 0 0 0 0 1\n"
    frames = list(FolderSequence(_folder(tmp_path / "s", ["b", "a", "c"], poses)))
    assert [f.stem for f in frames] == ["a", "b", "c"]
    assert [f.time_s for f in frames] == [5.0, 6.0, 2.0]
    assert frames[1].world_T_camera[0, 3] == 2.0 and frames[2].world_T_camera is None


@pytest.mark.parametrize("text, message", [
    ("1 2 3\n", "line 1: expected 8 finite numbers"),
    ("# ok\n1 0 0 0 0 0 0 1\n1 0 0 x 0 0 0 1\n", "line 3: expected 8 numbers"),
    ("1 0 0 0 0 0 0 0\n", "line 1: the quaternion"),
    ("# nothing\n", "no poses"),
    ("2 0 0 0 0 0 0 1\n1 0 0 0 0 0 0 1\n", "line 2: time goes backwards"),
])
def test_bad_trajectories_are_one_line_naming_the_line(tmp_path, text, message):
    path = tmp_path / "poses.txt"
    path.write_text(text)
    with pytest.raises(InputError, match=message):
        read_tum_poses(path)


def test_a_synthetic_approach_becomes_one_node_at_the_true_first_step(tmp_path, capsys):
    seq, out = tmp_path / "seq", tmp_path / "nodes.json"
    assert main(["synth", "--sequence", "approach", "--out", str(seq), "--n", "5"]) == 0
    truth = json.loads((seq / "truth.json").read_text())["stairs"][0]
    assert main(["nodes", "--sequence", str(seq), "--floor-z", "0", "--lines", "lsd",
                 "--json", str(out)]) == 0
    rec = json.loads(out.read_text())
    assert len(rec["frames"]) == 5 and sum(f["detected"] for f in rec["frames"]) >= 4
    confirmed = [n for n in rec["nodes"] if n["confirmed"]]
    assert len(confirmed) == 1 and confirmed[0]["direction"] == "up"
    assert np.linalg.norm(np.subtract(confirmed[0]["first_step_w_m"],
                                      truth["first_step_w_m"])) < 0.05
    assert abs(confirmed[0]["yaw_deg"] - truth["yaw_deg"]) < 1.0
    # The same trajectory as a robot base's, with the camera 0.3 m ahead of it and 0.5 m up,
    # pitched down: --base-to-camera gives the same node back.
    from stairloc.inference.geometry.gravity import matrix_to_quaternion, quaternion_to_matrix

    base_T_cam = np.eye(4)
    c, s_ = np.cos(np.radians(10)), np.sin(np.radians(10))
    base_T_cam[:3, :3] = np.array([[0.0, -s_, c], [-1.0, 0.0, 0.0], [0.0, -c, -s_]])
    base_T_cam[:3, 3] = [0.3, 0.0, 0.5]
    assert np.allclose(base_T_cam[:3, :3] @ base_T_cam[:3, :3].T, np.eye(3))
    lines = []
    for line in (seq / "poses.txt").read_text().splitlines():
        if line.startswith("#"):
            continue
        t, *v = (float(x) for x in line.split())
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = quaternion_to_matrix(np.array(v[3:])), v[:3]
        B = T @ np.linalg.inv(base_T_cam)
        q = matrix_to_quaternion(B[:3, :3])
        lines.append(f"{t:.6f} " + " ".join(f"{x:.9f}" for x in (*B[:3, 3], *q)))
    (seq / "poses.txt").write_text("\n".join(lines) + "\n")
    (tmp_path / "base.yaml").write_text(
        "matrix: " + json.dumps(base_T_cam.tolist()) + "\n")
    out2 = tmp_path / "nodes_base.json"
    assert main(["nodes", "--sequence", str(seq), "--floor-z", "0", "--lines", "lsd",
                 "--base-to-camera", str(tmp_path / "base.yaml"), "--json", str(out2)]) == 0
    again = [n for n in json.loads(out2.read_text())["nodes"] if n["confirmed"]]
    assert len(again) == 1
    np.testing.assert_allclose(again[0]["first_step_w_m"], confirmed[0]["first_step_w_m"],
                               atol=1e-3)
    assert math.isclose(truth["yaw_deg"], 10.0, abs_tol=1e-6)
    capsys.readouterr()
    assert main(["nodes", "--sequence", str(tmp_path / "nowhere"), "--json", str(out)]) == 2
    assert "nowhere: not a folder" in one_line_error(capsys)


def test_imu_orientations_give_the_gravity_of_frames_without_a_pose(tmp_path, capsys):
    import math

    from stairloc.inference.sequence import FolderSequence, read_imu_orientations

    seq = tmp_path / "seq"
    assert main(["synth", "--sequence", "approach", "--out", str(seq), "--n", "3"]) == 0
    # The same orientations as the poses, and no poses: every frame has gravity, none a pose.
    lines = [ln.split() for ln in (seq / "poses.txt").read_text().splitlines()
             if not ln.startswith("#")]
    (seq / "imu.txt").write_text("".join(f"{v[0]} {' '.join(v[4:])}\n" for v in lines))
    poses = FolderSequence(seq)
    frames_with_poses = list(poses)
    (seq / "poses.txt").unlink()
    frames = list(FolderSequence(seq))
    assert all(f.world_T_camera is None for f in frames)
    for a, b in zip(frames_with_poses, frames, strict=True):
        np.testing.assert_allclose(b.world_R_camera, a.world_T_camera[:3, :3], atol=1e-8)
    out = tmp_path / "nodes.json"
    assert main(["nodes", "--sequence", str(seq), "--lines", "lsd", "--json", str(out)]) == 0
    rec = json.loads(out.read_text())
    # Localized with the IMU's gravity (the direction is known: no 'ambiguous' from an assumed
    # gravity), but nothing to fuse without positions.
    assert [f["gravity_source"] for f in rec["frames"]] == ["imu"] * 3
    assert sum(f["direction"] == "up" for f in rec["frames"]) >= 2 and rec["nodes"] == []
    (seq / "imu.txt").write_text("0.0 0 0 0 1\n0.1 0 0 1\n")
    with pytest.raises(InputError, match=r"imu.txt: line 2: expected 5 finite numbers"):
        read_imu_orientations(seq / "imu.txt")
    assert math.isfinite(frames[0].time_s)
    capsys.readouterr()


def test_run_writes_its_folder_whole_or_not_at_all(tmp_path, capsys):
    seq, out = tmp_path / "seq", tmp_path / "run"
    assert main(["synth", "--sequence", "approach", "--out", str(seq), "--n", "4"]) == 0
    (tmp_path / "run.partial").mkdir()                 # left by an interrupted run
    (tmp_path / "run.partial" / "frames.jsonl").write_text("stale\n")
    assert main(["run", "--source", str(seq), "--floor-z", "0", "--lines", "lsd",
                 "--out", str(out), "--vis"]) == 0
    vis = sorted((out / "vis").iterdir())
    assert [p.stem for p in vis] == sorted(p.stem for p in (seq / "rgb").iterdir())
    assert cv2.imread(str(vis[0])).shape == cv2.imread(str(next((seq / "rgb").iterdir()))).shape
    assert not (tmp_path / "run.partial").exists()
    lines = [json.loads(x) for x in (out / "frames.jsonl").read_text().splitlines()]
    assert [r["stem"] for r in lines] == sorted(p.stem for p in (seq / "rgb").iterdir())
    assert all(r["frame"].startswith("camera") and len(r["world_T_camera"]) == 4 for r in lines)
    nodes = json.loads((out / "nodes.json").read_text())
    assert nodes["frames"] == 4 and [n["confirmed"] for n in nodes["nodes"]] == [True]
    assert {r["node"] for r in lines if r["detected"]} == {0}
    ros = json.loads((out / "nodes_ros.json").read_text())
    position = ros["poses"][0]["pose"]["pose"]["position"]
    assert [position[k] for k in "xyz"] == pytest.approx(nodes["nodes"][0]["first_step_w_m"])
    assert ros["markers"]["markers"][0]["action"] == 3 and len(ros["markers"]["markers"]) >= 2
    plan = cv2.imread(str(out / "top_view.png"))
    assert plan is not None and plan.shape[0] == 640 and plan.shape[1] > 640
    # The node's colour (the first of the top view's) is drawn on the plan.
    from stairloc.inference.top_view import STAIR_COLOURS

    assert np.all(plan[:, :640] == STAIR_COLOURS[0], axis=2).sum() > 20
    capsys.readouterr()
    assert main(["run", "--source", str(seq), "--out", str(out)]) == 2
    assert "exists; a run is written only where nothing is" in one_line_error(capsys)
    # A frame that cannot be read stops the run with one line, and no folder is left.
    stems = sorted(p.name for p in (seq / "depth").iterdir())
    (seq / "depth" / stems[2]).write_bytes(b"not a png")
    assert main(["run", "--source", str(seq), "--out", str(tmp_path / "run2")]) == 2
    assert stems[2] in one_line_error(capsys)
    assert not (tmp_path / "run2").exists()


def test_the_camera_height_is_above_the_floor_the_base_stands_on():
    """A base pose gives each frame its own floor (a robot that climbed a flight stands a floor
    higher): the camera height is measured from it unless --floor-z names one floor."""
    from types import SimpleNamespace

    from stairloc.cli.nodes import localize_and_fuse
    from stairloc.inference.sequence import CameraPosesFromBase, SequenceFrame

    base_T_cam = np.eye(4)
    base_T_cam[:3, :3] = [[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]   # level
    base_T_cam[:3, 3] = [0.2, 0.0, 0.65]
    frames = []
    for k, floor in enumerate((0.0, 0.0, 2.55)):          # the last one on the landing
        base = np.eye(4)
        base[:3, 3] = [k * 0.5, 0.0, floor]
        frames.append(SequenceFrame(str(k), float(k), np.zeros((4, 4, 3), np.uint8),
                                    np.ones((4, 4), np.float32), base, base[:3, :3]))
    seq = list(CameraPosesFromBase(_Listed(frames), base_T_cam))
    assert [f.floor_z for f in seq] == [0.0, 0.0, 2.55]
    np.testing.assert_allclose([f.world_T_camera[2, 3] for f in seq], [0.65, 0.65, 3.2])

    class Heights:
        config = PipelineConfig()

        def __init__(self):
            self.seen = []

        def localize(self, rgb, depth, intr, frame=None, carried_roi=None):
            self.seen.append(frame.camera_height_m)
            return SimpleNamespace(estimate=None, roi=None)

    class Tracker:
        def update(self, *a):
            return None

    for floor_z, want in ((None, [0.65, 0.65, 0.65]), (0.0, [0.65, 0.65, 3.2])):
        pipe = Heights()
        list(localize_and_fuse(_Listed(seq), pipe, Tracker(), floor_z))
        np.testing.assert_allclose(pipe.seen, want, atol=1e-12)


class _Listed(list):
    """Frames as a sequence (no intrinsics needed by the stand-in pipeline)."""

    intrinsics = None
