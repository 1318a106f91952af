"""RealSense viewer recordings (.bag in librealsense's layout): depth registered to the colour
camera with the recording's extrinsics, depth units, gravity from the accelerometer, and the
command line reading such a file. The recordings are written here (rs_recording.py)."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from rs_recording import RecordedFrame, Recording, rgb_to_yuyv, write_recording
from test_registration import COLOUR, DEPTH, pose, rot

from stairloc.cli import main
from stairloc.data.synth.render import CameraSpec, render
from stairloc.data.synth.staircase import StairSpec
from stairloc.inference.common.errors import InputError
from stairloc.inference.geometry.camera import Intrinsics
from stairloc.inference.geometry.registration import register_depth

from conftest import one_line_error

pytest.importorskip("rosbags", reason="the [ros] extra (rosbags) is not installed")

from stairloc.rosio.realsense_bag import RealSenseBagSequence

MAX_RANGE_M = 6.0
# The depth camera 15 mm left of the colour camera and turned 2 deg about y, 1 deg about x;
# the group's reference is a third stream (the SDK's pin stream need not be recorded), so the
# reader must compose the two extrinsics.
COLOUR_T_DEPTH = pose(rot("y", 2.0) @ rot("x", 1.0), [0.015, 0.001, -0.002])
DEPTH_T_REF = pose(rot("z", 0.5), [-0.05, 0.0, 0.0])
COLOUR_T_REF = COLOUR_T_DEPTH @ DEPTH_T_REF


@pytest.fixture(scope="module")
def scene():
    """An ascending flight 2.5 m ahead, yawed 10 deg (the end-to-end tests' frame), and the
    depth the recording's depth camera sees of it (the colour camera's exact depth moved into
    the depth camera's frame, its own size and intrinsics)."""
    f = render(StairSpec("up", origin_xy=(0.2, 2.5), yaw_rad=np.radians(10.0)), CameraSpec())
    depth_cam = register_depth(f.depth_exact, COLOUR, DEPTH, np.linalg.inv(COLOUR_T_DEPTH))
    depth_cam[depth_cam > MAX_RANGE_M] = 0.0          # a sensor's range (the floor runs on)
    return f, depth_cam


def _recording(tmp_path, scene, n=2, **kw):
    f, depth_cam = scene
    # The accelerometer's axes turned 90 deg about z from the reference's; at rest it reads
    # the reaction to gravity (up = -y in a level camera's frame).
    accel_T_ref = pose(rot("z", 90.0), [0.01, 0.0, 0.0])
    up_colour = -np.asarray(f.camera.gravity_camera)
    up_accel = accel_T_ref[:3, :3] @ COLOUR_T_REF[:3, :3].T @ up_colour
    rec = Recording(COLOUR, DEPTH, COLOUR_T_REF, DEPTH_T_REF, accel_T_ref,
                    **{"depth_units": 0.0001, **kw})
    frames = [RecordedFrame(1700000000.0 + k / 30 + 0.003, 1700000000.0 + k / 30, f.rgb,
                            depth_cam, 9.81 * up_accel) for k in range(n)]
    return write_recording(tmp_path / "rec.bag", rec, frames)


def test_a_recording_reads_as_colour_frames_with_registered_depth_and_gravity(tmp_path, scene):
    f, _ = scene
    seq = RealSenseBagSequence(_recording(tmp_path, scene))
    assert seq.intrinsics == COLOUR
    assert seq.depth_scale == pytest.approx(0.0001)           # the recording's, not 0.001
    assert np.allclose(seq.layout.colour_T_depth, COLOUR_T_DEPTH, atol=1e-6)
    frames = list(seq)
    assert len(frames) == 2
    fr = frames[0]
    assert fr.depth.shape == (480, 640) and fr.rgb.shape == (480, 640, 3)
    assert np.array_equal(fr.rgb, f.rgb)
    # The depth camera's field (+-29.5 deg down) covers the colour image's rows 24-456.
    truth = np.where(f.depth_exact < MAX_RANGE_M, f.depth_exact, 0.0)[30:450]
    got = fr.depth[30:450]
    both = (got > 0) & (truth > 0)
    assert both.sum() > 0.97 * (truth > 0).sum()
    assert not (fr.depth[:20] > 0).any() and not (fr.depth[-20:] > 0).any()
    err = np.abs(got[both] - truth[both])
    assert np.median(err) < 0.002 and np.percentile(err, 90) < 0.01
    # Gravity from the accelerometer, through its extrinsics into the colour frame.
    down = fr.world_R_camera.T @ np.array([0.0, 0.0, -1.0])
    assert np.degrees(np.arccos(np.clip(down @ f.camera.gravity_camera, -1, 1))) < 0.01


def test_colour_in_yuyv_decodes_to_the_image(tmp_path, scene):
    f, _ = scene
    seq = RealSenseBagSequence(_recording(tmp_path, scene, n=1, colour_encoding="YUYV"))
    rgb = next(iter(seq)).rgb
    assert rgb.shape == f.rgb.shape
    # YUYV halves the chroma: a colour image, within a few levels (more at colour edges)
    diff = np.abs(rgb.astype(int) - f.rgb.astype(int))
    assert np.median(diff) <= 2 and np.percentile(diff, 95) <= 12
    assert cv2.cvtColor(rgb_to_yuyv(f.rgb), cv2.COLOR_YUV2RGB_YUY2).shape == f.rgb.shape


def test_run_localizes_a_recording_as_it_does_the_aligned_frame(tmp_path, scene):
    f, _ = scene
    bag = _recording(tmp_path, scene)
    assert main(["run", "--source", str(bag), "--out", str(tmp_path / "out")]) == 0
    recs = [json.loads(line) for line in (tmp_path / "out" / "frames.jsonl").read_text()
            .splitlines()]
    assert len(recs) == 2
    # The same frame with the colour camera's own exact depth.
    cv2.imwrite(str(tmp_path / "rgb.png"), f.rgb[:, :, ::-1])
    cv2.imwrite(str(tmp_path / "depth.png"), np.round(f.depth_exact * 1000).astype(np.uint16))
    (tmp_path / "cam.yaml").write_text(json.dumps({"fx": 382.0, "fy": 382.0, "cx": 320.0,
                                                   "cy": 240.0, "width": 640, "height": 480}))
    assert main(["localize", "--rgb", str(tmp_path / "rgb.png"), "--depth",
                 str(tmp_path / "depth.png"), "--intrinsics", str(tmp_path / "cam.yaml"),
                 "--gravity", "0,1,0", "--json", str(tmp_path / "ref.json")]) == 0
    ref = json.loads((tmp_path / "ref.json").read_text())
    assert ref["detected"] and ref["direction"] == "up"
    for r in recs:
        assert r["detected"] and r["direction"] == ref["direction"]
        assert r["gravity_source"] == "imu"
        assert np.linalg.norm(np.subtract(r["first_step_m"], ref["first_step_m"])) < 0.02
        assert abs(r["yaw_deg"] - ref["yaw_deg"]) < 0.5


def test_a_recording_without_colour_or_of_an_old_format_is_one_clear_line(tmp_path, scene,
                                                                         capsys):
    f, depth_cam = scene
    frames = [RecordedFrame(1.0, 1.0, f.rgb, depth_cam)]
    no_colour = write_recording(tmp_path / "depth_only.bag",
                                Recording(COLOUR, DEPTH, COLOUR_T_REF, DEPTH_T_REF,
                                          streams=("Depth",)), frames)
    with pytest.raises(InputError, match=r"without a Color stream \(it has: "
                                         r"/device_0/sensor_0/Depth_0\)"):
        RealSenseBagSequence(no_colour)
    uncalibrated = write_recording(tmp_path / "k0.bag", Recording(
        Intrinsics(0.0, 0.0, 0.0, 0.0, 640, 480), DEPTH, COLOUR_T_REF, DEPTH_T_REF), frames)
    with pytest.raises(InputError, match="Color_0/info/camera_info has no calibration"):
        RealSenseBagSequence(uncalibrated)
    old = write_recording(tmp_path / "v2.bag", Recording(COLOUR, DEPTH, COLOUR_T_REF,
                                                         DEPTH_T_REF, version=2), frames)
    with pytest.raises(InputError, match="format version 2"):
        RealSenseBagSequence(old)
    apart = write_recording(tmp_path / "apart.bag", Recording(COLOUR, DEPTH, COLOUR_T_REF,
                                                             DEPTH_T_REF),
                            [RecordedFrame(5.0, 1.0, f.rgb, depth_cam)])
    with pytest.raises(InputError, match=r"no depth frame has a colour frame within 20 ms .*1 "
                                         r"depth frames at 1.000-1.000 s, 1 colour frames at "
                                         r"5.000-5.000 s"):
        RealSenseBagSequence(apart)
    assert main(["run", "--source", str(no_colour), "--out", str(tmp_path / "o")]) == 2
    assert "without a Color stream" in one_line_error(capsys)
    bag = _recording(tmp_path, scene, n=1)
    assert main(["run", "--source", str(bag), "--out", str(tmp_path / "o"),
                 "--intrinsics", str(tmp_path / "x.yaml")]) == 2
    assert "--intrinsics not used with it" in one_line_error(capsys)
    assert not (tmp_path / "o").exists() and not (tmp_path / "o.partial").exists()
