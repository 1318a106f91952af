"""ROS bags in (stairloc.rosio, the [ros] extra): a rendered sequence written as ROS 1, ROS 2 MCAP
and ROS 2 SQLite bags reads back frame for frame, `stairloc nodes --bag` fuses it into the true
stair node, and each message kind and mistake is decoded or named. Camera frame: OpenCV optical;
world z up; metres."""

from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest

pytest.importorskip("rosbags", reason="the [ros] extra (rosbags) is not installed")

from rosbags.typesys import Stores, get_typestore

from stairloc.cli import main
from stairloc.inference.common.errors import InputError
from stairloc.inference.sequence import FolderSequence
from stairloc.rosio.bag import (
    BagSequence,
    BagTopics,
    decode_colour,
    decode_depth,
    intrinsics_from_info,
    pose_matrix,
    raw_stamp,
)
from stairloc.rosio.write import DEFAULT_TOPICS, FORMATS, write_bag

ROS2 = get_typestore(Stores.ROS2_HUMBLE)
T = ROS2.types


@pytest.fixture(scope="module")
def sequence(tmp_path_factory):
    out = tmp_path_factory.mktemp("seq") / "approach"
    assert main(["synth", "--sequence", "approach", "--out", str(out), "--n", "4"]) == 0
    return out


@pytest.mark.parametrize("fmt", FORMATS)
def test_a_sequence_written_as_a_bag_reads_back_frame_for_frame(sequence, tmp_path, fmt):
    bag = write_bag(sequence, tmp_path / ("b.bag" if fmt == "ros1" else "b"), fmt)
    seq = BagSequence(bag, DEFAULT_TOPICS)
    ref = list(FolderSequence(sequence))
    got = list(seq)
    assert len(seq) == len(got) == len(ref) == 4
    assert seq.intrinsics == FolderSequence(sequence).intrinsics
    for a, b in zip(ref, got, strict=True):
        assert np.array_equal(a.rgb, b.rgb)
        np.testing.assert_allclose(a.depth, b.depth, atol=1e-6)        # millimetres both ways
        assert abs(a.time_s - b.time_s) < 1e-6
        np.testing.assert_allclose(a.world_T_camera, b.world_T_camera, atol=1e-8)


@pytest.mark.parametrize("fmt", FORMATS)
def test_stamps_read_from_the_bytes_are_the_deserialized_ones(sequence, tmp_path, fmt):
    from rosbags.highlevel import AnyReader

    bag = write_bag(sequence, tmp_path / ("b.bag" if fmt == "ros1" else "b"), fmt)
    with AnyReader([bag]) as reader:
        n = 0
        for conn, _, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            if not hasattr(msg, "header"):
                continue
            want = float(msg.header.stamp.sec) + 1e-9 * float(msg.header.stamp.nanosec)
            assert raw_stamp(raw, reader.is2) == want, conn.topic
            n += 1
    assert n >= 12      # colour, depth and camera info of 4 frames at least
    assert raw_stamp(b"\x00\x01\x00", True) is None                  # too short
    assert raw_stamp(b"\x07" * 16, True) is None                       # not CDR
    big = b"\x00\x00\x00\x00" + (5).to_bytes(4, "big") + (250_000_000).to_bytes(4, "big")
    assert raw_stamp(big, True) == 5.25


def test_nodes_from_a_bag_are_the_true_stair(sequence, tmp_path, capsys):
    bag = write_bag(sequence, tmp_path / "mcap", "ros2-mcap")
    truth = json.loads((sequence / "truth.json").read_text())["stairs"][0]
    out = tmp_path / "nodes.json"
    assert main(["nodes", "--bag", str(bag), "--pose-topic", DEFAULT_TOPICS.pose,
                 "--floor-z", "0", "--json", str(out)]) == 0
    rec = json.loads(out.read_text())
    confirmed = [n for n in rec["nodes"] if n["confirmed"]]
    assert len(rec["frames"]) == 4 and len(confirmed) == 1
    assert confirmed[0]["direction"] == "up"
    assert np.linalg.norm(np.subtract(confirmed[0]["first_step_w_m"],
                                      truth["first_step_w_m"])) < 0.05
    assert abs(confirmed[0]["yaw_deg"] - truth["yaw_deg"]) < 1.0
    # Without a pose topic every frame is localized, and none can be fused.
    assert main(["nodes", "--bag", str(bag), "--json", str(out)]) == 0
    rec = json.loads(out.read_text())
    assert sum(f["detected"] for f in rec["frames"]) >= 3 and rec["nodes"] == []
    capsys.readouterr()


TF = ("map", "camera_color_optical_frame")


@pytest.mark.parametrize("fmt", FORMATS)
def test_poses_from_a_tf_tree_are_the_camera_poses(sequence, tmp_path, fmt):
    # map -> odom -> base_footprint on /tf; base_footprint -> camera_link -> optical frame on
    # /tf_static.
    bag = write_bag(sequence, tmp_path / ("b.bag" if fmt == "ros1" else "b"), fmt, poses="tf")
    seq = BagSequence(bag, BagTopics(DEFAULT_TOPICS.rgb, DEFAULT_TOPICS.depth,
                                     DEFAULT_TOPICS.info, tf=TF))
    ref = list(FolderSequence(sequence))
    got = list(seq)
    assert len(got) == len(ref) == 4
    for a, b in zip(ref, got, strict=True):
        np.testing.assert_allclose(b.world_T_camera, a.world_T_camera, atol=1e-9)
        np.testing.assert_allclose(b.world_R_camera, a.world_T_camera[:3, :3], atol=1e-9)
    # Another frame of the same tree: the robot base, not the camera.
    base = list(BagSequence(bag, BagTopics(DEFAULT_TOPICS.rgb, DEFAULT_TOPICS.depth,
                                           DEFAULT_TOPICS.info, tf=("map", "base_footprint"))))
    assert not np.allclose(base[0].world_T_camera, ref[0].world_T_camera, atol=1e-3)


def test_nodes_from_a_tf_tree_and_its_mistakes(sequence, tmp_path, capsys):
    bag = write_bag(sequence, tmp_path / "tf.bag", "ros1", poses="tf")
    truth = json.loads((sequence / "truth.json").read_text())["stairs"][0]
    out = tmp_path / "nodes.json"
    assert main(["nodes", "--bag", str(bag), "--tf", ":".join(TF), "--floor-z", "0",
                 "--json", str(out)]) == 0
    confirmed = [n for n in json.loads(out.read_text())["nodes"] if n["confirmed"]]
    assert len(confirmed) == 1
    assert np.linalg.norm(np.subtract(confirmed[0]["first_step_w_m"],
                                      truth["first_step_w_m"])) < 0.05
    # The base frame gives each frame its floor: the same node without --floor-z.
    out2 = tmp_path / "nodes_base.json"
    assert main(["nodes", "--bag", str(bag), "--tf", ":".join(TF), "--tf-base",
                 "base_footprint", "--json", str(out2)]) == 0
    again = [n for n in json.loads(out2.read_text())["nodes"] if n["confirmed"]]
    assert len(again) == 1 and again[0]["direction"] == "up"
    np.testing.assert_allclose(again[0]["first_step_w_m"], confirmed[0]["first_step_w_m"],
                               atol=1e-6)
    seq = BagSequence(bag, BagTopics(DEFAULT_TOPICS.rgb, DEFAULT_TOPICS.depth,
                                     DEFAULT_TOPICS.info, tf=TF, tf_base="base_footprint"))
    np.testing.assert_allclose([f.floor_z for f in seq], 0.0, atol=1e-9)
    capsys.readouterr()
    assert main(["nodes", "--bag", str(bag), "--tf-base", "base_footprint", "--json",
                 str(out)]) == 2
    assert "--tf-base: only with --tf" in _one_line_error(capsys)
    assert main(["nodes", "--bag", str(bag), "--tf", "map", "--json", str(out)]) == 2
    assert "--tf: expected WORLD:CAMERA" in _one_line_error(capsys)
    assert main(["nodes", "--bag", str(bag), "--tf", "world:camera_link", "--json",
                 str(out)]) == 2
    err = _one_line_error(capsys)
    assert "no frame 'world' (the world frame)" in err and "base_footprint, camera_color" in err
    plain = write_bag(sequence, tmp_path / "plain.bag", "ros1")
    assert main(["nodes", "--bag", str(plain), "--tf", ":".join(TF), "--pose-topic",
                 DEFAULT_TOPICS.pose, "--json", str(out)]) == 2
    assert "a pose topic or the TF tree, not both" in _one_line_error(capsys)
    assert main(["nodes", "--bag", str(plain), "--tf", ":".join(TF), "--json", str(out)]) == 2
    assert "no /tf or /tf_static" in _one_line_error(capsys)


def _one_line_error(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0]
    return err[0]


def test_mistakes_are_one_line_naming_the_bag_or_topic(sequence, tmp_path, capsys):
    bag = write_bag(sequence, tmp_path / "b.bag", "ros1")
    out = str(tmp_path / "n.json")
    assert main(["nodes", "--bag", str(bag), "--depth-topic", "/depth", "--json", out]) == 2
    assert "no topic '/depth' for the depth" in _one_line_error(capsys)
    assert main(["nodes", "--bag", str(bag), "--pose-topic", DEFAULT_TOPICS.rgb,
                 "--json", out]) == 2
    assert "is sensor_msgs/msg/Image, expected geometry_msgs" in _one_line_error(capsys)
    (tmp_path / "junk.bag").write_bytes(b"not a bag at all")
    assert main(["nodes", "--bag", str(tmp_path / "junk.bag"), "--json", out]) == 2
    assert "not a readable ROS bag" in _one_line_error(capsys)
    assert main(["nodes", "--bag", str(tmp_path / "none.bag"), "--json", out]) == 2
    assert "no such bag" in _one_line_error(capsys)
    with pytest.raises(InputError, match="exists"):
        write_bag(sequence, bag, "ros1")
    with pytest.raises(InputError, match="expected one of ros1"):
        write_bag(sequence, tmp_path / "x", "ros3")


def test_without_the_extra_a_bag_is_refused_with_the_install_line(monkeypatch, tmp_path):
    import sys

    monkeypatch.setitem(sys.modules, "rosbags.highlevel", None)   # import fails
    with pytest.raises(InputError, match=r"\[ros\] extra: pip install 'stairloc\[ros\]'"):
        BagSequence(tmp_path, BagTopics("/a", "/b"))


def _stamp():
    return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=5, nanosec=0),
                                   frame_id="cam")


def test_colour_encodings_and_compressed_images_decode_to_rgb():
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (6, 5, 3), dtype=np.uint8)
    Image, Compressed = T["sensor_msgs/msg/Image"], T["sensor_msgs/msg/CompressedImage"]

    def image(enc, arr, pad=0):
        rows = arr.reshape(arr.shape[0], -1)
        rows = np.concatenate([rows, np.zeros((rows.shape[0], pad), np.uint8)], axis=1)
        return Image(header=_stamp(), height=arr.shape[0], width=arr.shape[1], encoding=enc,
                     is_bigendian=0, step=rows.shape[1], data=rows.reshape(-1))

    assert np.array_equal(decode_colour(image("rgb8", rgb), "/c"), rgb)
    assert np.array_equal(decode_colour(image("bgr8", rgb[:, :, ::-1].copy(), pad=3), "/c"), rgb)
    rgba = np.concatenate([rgb, np.full((6, 5, 1), 255, np.uint8)], axis=2)
    assert np.array_equal(decode_colour(image("rgba8", rgba), "/c"), rgb)
    png = cv2.imencode(".png", rgb[:, :, ::-1])[1].reshape(-1)
    assert np.array_equal(decode_colour(Compressed(header=_stamp(), format="png", data=png), "/c"),
                          rgb)
    with pytest.raises(InputError, match="/c: colour encoding 'bayer_rggb8'"):
        decode_colour(image("bayer_rggb8", rgb), "/c")
    # 4:2:2 YUV: a pair of pixels shares its chroma. Grey (U = V = 128) in studio range: Y 16
    # is black, 235 white; UYVY (ROS's yuv422) and YUYV hold the same bytes in another order.
    y = np.array([[16, 235, 126, 126]], np.uint8)
    yuyv = np.stack([y, np.full_like(y, 128)], axis=-1)              # Y0 U Y1 V ...
    uyvy = yuyv[..., ::-1].copy()                                    # U Y0 V Y1 ...
    for enc, arr in (("YUYV", yuyv), ("yuv422", uyvy)):
        got = decode_colour(image(enc, arr), "/c")
        assert got.shape == (1, 4, 3)
        assert np.abs(got[0, :, 0].astype(int) - [0, 255, 128, 128]).max() <= 2
        assert np.ptp(got.astype(int), axis=2).max() <= 1                 # grey
    with pytest.raises(InputError, match="/c: YUYV colour of an odd width"):
        decode_colour(image("YUYV", yuyv[:, :3].copy()), "/c")
    with pytest.raises(InputError, match="cannot decode"):
        decode_colour(Compressed(header=_stamp(), format="jpeg",
                                 data=np.zeros(10, np.uint8)), "/c")


def test_depth_encodings_decode_to_metres():
    mm = np.array([[0, 1000, 2500], [65535, 1, 300]], dtype=np.uint16)
    Image, Compressed = T["sensor_msgs/msg/Image"], T["sensor_msgs/msg/CompressedImage"]
    for big in (0, 1):
        data = mm.astype(">u2" if big else "<u2").view(np.uint8).reshape(-1)
        msg = Image(header=_stamp(), height=2, width=3, encoding="16UC1", is_bigendian=big,
                    step=6, data=data)
        np.testing.assert_allclose(decode_depth(msg, "/d", 0.001), mm * 0.001, rtol=1e-6)
    metres = np.array([[np.nan, 1.5, 0.0], [np.inf, 2.25, -1.0]], dtype=np.float32)
    msg = Image(header=_stamp(), height=2, width=3, encoding="32FC1", is_bigendian=0, step=12,
                data=metres.view(np.uint8).reshape(-1))
    np.testing.assert_array_equal(decode_depth(msg, "/d", 0.001),
                                  [[0.0, 1.5, 0.0], [0.0, 2.25, 0.0]])
    # compressed_depth_image_transport: a 12-byte header, then a 16-bit PNG.
    png = np.concatenate([np.zeros(12, np.uint8), cv2.imencode(".png", mm)[1].reshape(-1)])
    msg = Compressed(header=_stamp(), format="16UC1; compressedDepth png", data=png)
    np.testing.assert_allclose(decode_depth(msg, "/d", 0.001), mm * 0.001, rtol=1e-6)
    with pytest.raises(InputError, match="depth encoding '8UC1'"):
        decode_depth(Image(header=_stamp(), height=1, width=1, encoding="8UC1", is_bigendian=0,
                           step=1, data=np.zeros(1, np.uint8)), "/d", 0.001)


def test_camera_info_and_every_pose_kind():
    Info = T["sensor_msgs/msg/CameraInfo"]
    roi = T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0,
                                                 do_rectify=False)
    k = np.array([600.0, 0, 320, 0, 610, 240, 0, 0, 1])
    info = Info(header=_stamp(), height=480, width=640, distortion_model="plumb_bob",
                d=np.array([0.1, -0.05, 0.001, 0.002, 0.01]), k=k, r=np.eye(3).reshape(-1),
                p=np.zeros(12), binning_x=0, binning_y=0, roi=roi)
    intr = intrinsics_from_info(info, "/info")
    assert (intr.fx, intr.fy, intr.cx, intr.cy, intr.width, intr.height) == (
        600.0, 610.0, 320.0, 240.0, 640, 480)
    assert intr.dist == pytest.approx((0.1, -0.05, 0.001, 0.002, 0.01))
    with pytest.raises(InputError, match="without a calibration"):
        intrinsics_from_info(Info(header=_stamp(), height=480, width=640, distortion_model="",
                                  d=np.zeros(0), k=np.zeros(9), r=np.eye(3).reshape(-1),
                                  p=np.zeros(12), binning_x=0, binning_y=0, roi=roi), "/info")
    c, s = math.cos(0.3), math.sin(0.3)           # 0.6 rad about z
    q = T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=s, w=c)
    p = T["geometry_msgs/msg/Point"](x=1.0, y=2.0, z=0.5)
    pose = T["geometry_msgs/msg/Pose"](position=p, orientation=q)
    want = np.eye(4)
    want[:3, :3] = [[math.cos(0.6), -math.sin(0.6), 0], [math.sin(0.6), math.cos(0.6), 0],
                    [0, 0, 1]]
    want[:3, 3] = [1.0, 2.0, 0.5]
    stamped = T["geometry_msgs/msg/PoseStamped"](header=_stamp(), pose=pose)
    cov = T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36))
    odom = T["nav_msgs/msg/Odometry"](
        header=_stamp(), child_frame_id="cam", pose=cov,
        twist=T["geometry_msgs/msg/TwistWithCovariance"](
            twist=T["geometry_msgs/msg/Twist"](linear=T["geometry_msgs/msg/Vector3"](
                x=0.0, y=0.0, z=0.0), angular=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0,
                                                                            z=0.0)),
            covariance=np.zeros(36)))
    tf = T["geometry_msgs/msg/TransformStamped"](
        header=_stamp(), child_frame_id="cam", transform=T["geometry_msgs/msg/Transform"](
            translation=T["geometry_msgs/msg/Vector3"](x=1.0, y=2.0, z=0.5), rotation=q))
    for msg in (stamped, T["geometry_msgs/msg/PoseWithCovarianceStamped"](header=_stamp(),
                                                                          pose=cov), odom, tf):
        np.testing.assert_allclose(pose_matrix(msg), want, atol=1e-12)


def test_topics_left_out_are_guessed_from_the_encodings(sequence, tmp_path):
    bag = write_bag(sequence, tmp_path / "b.bag", "ros1")
    seq = BagSequence(bag, BagTopics())
    assert (seq.topics.rgb, seq.topics.depth, seq.topics.info) == (
        DEFAULT_TOPICS.rgb, DEFAULT_TOPICS.depth, DEFAULT_TOPICS.info)
    assert seq.topics.pose is None and len(seq) == 4


def _tiny_bag(path, images: dict[str, tuple[str, tuple[int, int]]]):
    """A ROS 2 bag with one Image per topic: name -> (encoding, (height, width))."""
    from rosbags.rosbag2 import Writer

    with Writer(path, version=9) as writer:
        for topic, (enc, (h, w)) in images.items():
            size = {"rgb8": 3, "16UC1": 2}[enc]
            msg = T["sensor_msgs/msg/Image"](header=_stamp(), height=h, width=w, encoding=enc,
                                            is_bigendian=0, step=size * w,
                                            data=np.zeros(h * w * size, np.uint8))
            conn = writer.add_connection(topic, "sensor_msgs/msg/Image", typestore=ROS2)
            writer.write(conn, 5 * 10**9, ROS2.serialize_cdr(msg, "sensor_msgs/msg/Image"))
    return path


def test_an_ambiguous_bag_names_its_topics_and_sizes_must_agree(tmp_path):
    from stairloc.inference.geometry.camera import Intrinsics

    intr = Intrinsics(100.0, 100.0, 2.0, 2.0, 4, 4)
    two = _tiny_bag(tmp_path / "two", {"/a/image": ("rgb8", (4, 4)), "/b/image": ("rgb8", (4, 4)),
                                       "/depth": ("16UC1", (4, 4))})
    with pytest.raises(InputError, match=r"which topic is the colour image.*several "
                                         r"\(/a/image, /b/image\).*topics: /a/image"):
        BagSequence(two, BagTopics(), intr)
    assert len(BagSequence(two, BagTopics(rgb="/b/image"), intr)) == 1
    skew = _tiny_bag(tmp_path / "skew", {"/color": ("rgb8", (4, 4)), "/depth": ("16UC1", (3, 4))})
    seq = BagSequence(skew, BagTopics(), intr)
    with pytest.raises(InputError, match=r"colour \(/color\) is 4x4, the depth \(/depth\) 4x3.*"
                                         r"expected depth aligned to the colour image"):
        list(seq)


def _down(world_R_camera: np.ndarray) -> np.ndarray:
    return world_R_camera.T @ np.array([0.0, 0.0, -1.0])


@pytest.mark.parametrize("fmt", ["ros1", "ros2-mcap"])
@pytest.mark.parametrize("rotated", [False, True])
def test_an_imu_topic_gives_gravity_to_frames_without_a_pose(sequence, tmp_path, caplog, fmt,
                                                             rotated):
    from stairloc.inference.geometry.gravity import quaternion_to_matrix
    from stairloc.rosio.write import IMU_TOPIC

    # The IMU's axes: the camera's (a RealSense's), or turned 90 deg about x and 20 about z
    # with their /tf_static, which the reader must apply.
    camera_R_imu = (quaternion_to_matrix(np.array([0.2588190, 0.0, 0.0, 0.9659258]))
                    @ quaternion_to_matrix(np.array([0.0, 0.0, 0.1736482, 0.9848078]))
                    if rotated else np.eye(3))
    bag = write_bag(sequence, tmp_path / ("b.bag" if fmt == "ros1" else "b"), fmt,
                    camera_R_imu=camera_R_imu)
    topics = BagTopics(DEFAULT_TOPICS.rgb, DEFAULT_TOPICS.depth, DEFAULT_TOPICS.info,
                       imu=IMU_TOPIC)   # no pose topic: gravity from the IMU alone
    with caplog.at_level("WARNING"):
        got = list(BagSequence(bag, topics))
    assert ("axes are taken as the camera's" in caplog.text) is not rotated
    ref = list(FolderSequence(sequence))
    for a, b in zip(ref, got, strict=True):
        assert b.world_T_camera is None and b.world_R_camera is not None
        cos = float(_down(a.world_T_camera[:3, :3]) @ _down(b.world_R_camera))
        assert math.degrees(math.acos(min(1.0, cos))) < 0.01
        assert np.allclose(b.world_R_camera @ b.world_R_camera.T, np.eye(3), atol=1e-9)
        assert np.linalg.det(b.world_R_camera) > 0.999
    if fmt == "ros1" and not rotated:   # stairloc nodes --imu-topic: each frame's gravity
        out = tmp_path / "n.json"
        assert main(["nodes", "--bag", str(bag), "--imu-topic", IMU_TOPIC,
                     "--json", str(out)]) == 0
        frames = json.loads(out.read_text())["frames"]
        assert [f["gravity_source"] for f in frames] == ["imu"] * 4
        assert sum(f["detected"] for f in frames) >= 3
    # Without the IMU topic those frames have no gravity; a wrong topic type is named.
    assert all(f.world_R_camera is None for f in BagSequence(bag, BagTopics(
        DEFAULT_TOPICS.rgb, DEFAULT_TOPICS.depth, DEFAULT_TOPICS.info)))
    with pytest.raises(InputError, match="expected sensor_msgs/msg/Imu"):
        BagSequence(bag, BagTopics(DEFAULT_TOPICS.rgb, DEFAULT_TOPICS.depth, DEFAULT_TOPICS.info,
                                   imu=DEFAULT_TOPICS.info))



def test_the_orientation_from_gravity_points_world_z_up():
    from stairloc.inference.geometry.gravity import world_R_from_gravity

    for down in ([0.0, 1.0, 0.0], [0.0, 0.6, 0.8], [0.0, 0.0, 1.0], [0.3, -0.1, 0.9]):
        d = np.asarray(down) / np.linalg.norm(down)
        R = world_R_from_gravity(d)
        np.testing.assert_allclose(R @ d, [0.0, 0.0, -1.0], atol=1e-12)
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0)


def test_synth_writes_a_bag_with_an_imu(tmp_path, capsys):
    from stairloc.rosio.write import IMU_TOPIC

    bag = tmp_path / "s.bag"
    assert main(["synth", "--sequence", "approach", "--out", str(tmp_path / "seq"), "--n", "2",
                 "--bag", str(bag), "--bag-imu"]) == 0
    frames = list(BagSequence(bag, BagTopics(DEFAULT_TOPICS.rgb, DEFAULT_TOPICS.depth,
                                             DEFAULT_TOPICS.info, imu=IMU_TOPIC)))
    truth = list(FolderSequence(tmp_path / "seq"))
    for a, b in zip(truth, frames, strict=True):
        assert float(_down(a.world_T_camera[:3, :3]) @ _down(b.world_R_camera)) > 0.99999
    assert main(["synth", "--config", "indoor", "--out", str(tmp_path / "x"), "--n", "1",
                 "--bag-imu"]) == 2
    assert "--bag-imu: only with --sequence" in capsys.readouterr().err
