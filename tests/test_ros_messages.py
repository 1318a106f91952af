"""Stair nodes as ROS-shaped messages, and the ROS 2 node's work, all without ROS: the core is
fed the messages of a bag written from a synthetic sequence (rosbags' own classes)."""

from __future__ import annotations

import json
import math
from types import SimpleNamespace

import numpy as np
import pytest

from stairloc.inference.stair_nodes import StairNode
from stairloc.rosio.messages import (
    CUBE,
    DELETEALL,
    LINE_LIST,
    fill_message,
    node_markers,
    node_pose,
    nosing_lines,
    stair_axes,
)


def _node(direction="up", rise=0.17, run=0.29, n_steps=4, yaw=30.0):
    away = np.array([-math.sin(math.radians(yaw)), math.cos(math.radians(yaw)), 0.0])
    return StairNode(3, np.array([1.0, 2.0, 0.17]), yaw, direction, 5, 10.0, 12.5, 0.02,
                     rise, run, 1.2, True, yaw_std_deg=0.4, away_w=away, n_steps=n_steps)


def test_the_pose_is_the_first_step_in_the_stair_frame_with_ros_covariance():
    node = _node()
    msg = node_pose(node, "map")
    assert msg["header"] == {"frame_id": "map", "stamp": {"sec": 12, "nanosec": 500_000_000}}
    p = msg["pose"]["pose"]["position"]
    assert (p["x"], p["y"], p["z"]) == (1.0, 2.0, 0.17)
    q = msg["pose"]["pose"]["orientation"]
    from stairloc.inference.geometry.gravity import quaternion_to_matrix

    R = quaternion_to_matrix(np.array([q["x"], q["y"], q["z"], q["w"]]))
    # x along the nosings (yaw 30 deg about world z), y down, z across them away.
    np.testing.assert_allclose(R[:, 0], [math.cos(math.radians(30)), math.sin(math.radians(30)),
                                         0.0], atol=1e-9)
    np.testing.assert_allclose(R[:, 1], [0, 0, -1], atol=1e-9)
    np.testing.assert_allclose(R[:, 2], node.away_w, atol=1e-9)
    cov = np.array(msg["pose"]["covariance"]).reshape(6, 6)
    assert cov.shape == (6, 6) and np.count_nonzero(cov - np.diag(np.diag(cov))) == 0
    np.testing.assert_allclose(np.diag(cov)[:3], 0.02**2)
    assert np.diag(cov)[5] == pytest.approx(math.radians(0.4) ** 2)
    json.dumps(msg)                                          # plain types only


def test_markers_draw_each_nosing_and_the_flight_box():
    node = _node()
    arr = node_markers([node], "map", 20.0)["markers"]
    assert [m["action"] for m in arr] == [DELETEALL, 0, 0]
    lines, box = arr[1], arr[2]
    assert lines["type"] == LINE_LIST and lines["id"] == 6 and len(lines["points"]) == 8
    pts = np.array([[p["x"], p["y"], p["z"]] for p in lines["points"]])
    # Each nosing is the node's width long, and each next one a run away and a rise up.
    np.testing.assert_allclose(np.linalg.norm(pts[1::2] - pts[0::2], axis=1), 1.2)
    mids = 0.5 * (pts[0::2] + pts[1::2])
    np.testing.assert_allclose(np.diff(mids, axis=0) @ node.away_w, 0.29)
    np.testing.assert_allclose(np.diff(mids[:, 2]), 0.17)
    assert box["type"] == CUBE and box["id"] == 7
    assert (box["scale"]["x"], box["scale"]["y"], box["scale"]["z"]) == pytest.approx(
        (1.2, 4 * 0.17, 4 * 0.29))
    # The box reaches from the floor below the first riser to the last nosing.
    c = box["pose"]["position"]
    assert c["z"] - box["scale"]["y"] / 2 == pytest.approx(0.0, abs=1e-9)
    assert c["z"] + box["scale"]["y"] / 2 == pytest.approx(mids[-1, 2], abs=1e-9)
    # A descending flight goes down from its brink; a brink alone is one line and no box.
    down = nosing_lines(_node("down"))
    assert np.diff([0.5 * (a + b) for a, b in down], axis=0)[:, 2] == pytest.approx([-0.17] * 3)
    brink = node_markers([_node("down", None, None, 1)], "map", 0.0)["markers"]
    assert len(brink) == 2 and len(brink[1]["points"]) == 2


def test_stair_axes_are_a_right_handed_rotation():
    R = stair_axes(_node(yaw=-70.0))
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)


class _Msg(SimpleNamespace):
    """A default-constructible message, as rclpy's are."""


def _marker():
    return _Msg(header=_Msg(stamp=_Msg()), pose=_Msg(position=_Msg(), orientation=_Msg()),
                scale=_Msg(), color=_Msg(), points=[])


def test_fill_message_copies_nested_fields_and_lists_into_message_objects():
    arr = node_markers([_node()], "map", 1.25)
    msg = fill_message(_Msg(markers=[]), arr, {"markers": _marker, "points": _Msg})
    assert len(msg.markers) == 3 and msg.markers[1].header.frame_id == "map"
    assert msg.markers[1].header.stamp.nanosec == 250_000_000
    assert msg.markers[1].points[3].x == arr["markers"][1]["points"][3]["x"]
    pose = fill_message(_Msg(header=_Msg(stamp=_Msg()),
                             pose=_Msg(pose=_Msg(position=_Msg(), orientation=_Msg()))),
                        node_pose(_node(), "odom"))
    assert len(pose.pose.covariance) == 36 and pose.header.frame_id == "odom"
    with pytest.raises(KeyError, match="markers"):
        fill_message(_Msg(), arr)


def test_the_node_core_turns_bag_messages_into_a_confirmed_stair(tmp_path):
    pytest.importorskip("rosbags")
    from rosbags.highlevel import AnyReader

    from stairloc.cli import main
    from stairloc.inference.pipeline import Pipeline
    from stairloc.rosio.node import StairNodeCore
    from stairloc.rosio.write import DEFAULT_TOPICS, write_bag

    seq = tmp_path / "approach"
    assert main(["synth", "--sequence", "approach", "--out", str(seq), "--n", "5"]) == 0
    truth = json.loads((seq / "truth.json").read_text())["stairs"][0]
    bag = write_bag(seq, tmp_path / "b.mcap.d", "ros2-mcap")
    core = StairNodeCore(Pipeline.open(), frame_id="world", floor_z=0.0)
    outs = []
    with AnyReader([bag]) as reader:
        for conn, _, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            handler = {DEFAULT_TOPICS.info: core.on_info, DEFAULT_TOPICS.pose: core.on_pose,
                       DEFAULT_TOPICS.rgb: core.on_colour,
                       DEFAULT_TOPICS.depth: core.on_depth}[conn.topic]
            outs += handler(msg)
    assert len(outs) == 5                        # every frame, whatever the messages' order
    published = [o for o in outs if o.markers is not None]
    assert published, [o.result.reason for o in outs]
    last = published[-1]
    assert len(last.poses) == 1 and last.poses[0]["header"]["frame_id"] == "world"
    p = last.poses[0]["pose"]["pose"]["position"]
    assert np.linalg.norm(np.subtract([p["x"], p["y"], p["z"]], truth["first_step_w_m"])) < 0.05
    assert last.markers["markers"][1]["color"]["g"] > 0.5      # ascending: green
    # Depth first, then the poses, then colour and info: each depth frame waits for them.
    core = StairNodeCore(Pipeline.open(), frame_id="world", floor_z=0.0)
    with AnyReader([bag]) as reader:
        msgs = [(conn.topic, reader.deserialize(raw, conn.msgtype))
                for conn, _, raw in reader.messages()]
    order = [DEFAULT_TOPICS.depth, DEFAULT_TOPICS.pose, DEFAULT_TOPICS.rgb, DEFAULT_TOPICS.info]
    handlers = {DEFAULT_TOPICS.info: core.on_info, DEFAULT_TOPICS.pose: core.on_pose,
                DEFAULT_TOPICS.rgb: core.on_colour, DEFAULT_TOPICS.depth: core.on_depth}
    late = []
    for topic in order:
        for t, msg in msgs:
            if t == topic:
                late += handlers[topic](msg)
    assert len(late) == 5 and not core._pending
    # A depth image whose colour never comes is dropped once later ones show it will not.
    depth = next(m for t, m in msgs if t == DEFAULT_TOPICS.depth)
    stamps = sorted(m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec
                    for t, m in msgs if t == DEFAULT_TOPICS.rgb)
    gap = 0.5 * (stamps[0] + stamps[1])                      # between two colour images
    assert stamps[1] - stamps[0] > 4 * core.max_dt_s
    stray = type(depth)(**{**depth.__dict__, "header": type(depth.header)(
        stamp=type(depth.header.stamp)(sec=int(gap), nanosec=int(round(gap % 1 * 1e9))),
        frame_id="x")})
    assert core.on_depth(stray) == [] and not core._pending


def test_the_node_core_takes_base_odometry_and_the_camera_on_the_base(tmp_path):
    """The poses as a robot base's /odom (origin 0.2 m above the floor) with the camera 0.5 m
    above it: the same stair, each frame's camera height 0.7 m above the base's floor."""
    pytest.importorskip("rosbags")
    from types import SimpleNamespace

    from rosbags.highlevel import AnyReader

    from stairloc.cli import main
    from stairloc.inference.geometry.gravity import matrix_to_quaternion
    from stairloc.inference.pipeline import Pipeline
    from stairloc.rosio.bag import pose_matrix
    from stairloc.rosio.node import StairNodeCore
    from stairloc.rosio.write import DEFAULT_TOPICS, write_bag

    seq = tmp_path / "approach"
    assert main(["synth", "--sequence", "approach", "--out", str(seq), "--n", "5"]) == 0
    truth = json.loads((seq / "truth.json").read_text())["stairs"][0]
    bag = write_bag(seq, tmp_path / "b.mcap.d", "ros2-mcap")
    # The camera as it sits on a level base whose origin is 0.2 m above the floor under it.
    from stairloc.inference.sequence import FolderSequence
    from stairloc.rosio.write import _base_T_optical

    base_T_cam = _base_T_optical(next(iter(FolderSequence(seq))).world_T_camera)
    base_T_cam[2, 3] -= 0.2
    assert base_T_cam[2, 3] == pytest.approx(0.5)

    def as_base(msg):
        B = pose_matrix(msg) @ np.linalg.inv(base_T_cam)
        q = matrix_to_quaternion(B[:3, :3])
        pose = SimpleNamespace(position=SimpleNamespace(x=B[0, 3], y=B[1, 3], z=B[2, 3]),
                               orientation=SimpleNamespace(x=q[0], y=q[1], z=q[2], w=q[3]))
        return SimpleNamespace(header=msg.header, pose=pose)

    core = StairNodeCore(Pipeline.open(), frame_id="odom", base_T_camera=base_T_cam,
                         base_height_m=0.2)
    outs = []
    with AnyReader([bag]) as reader:
        for conn, _, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.topic == DEFAULT_TOPICS.pose:
                outs += core.on_pose(as_base(msg))
            else:
                outs += {DEFAULT_TOPICS.info: core.on_info, DEFAULT_TOPICS.rgb: core.on_colour,
                         DEFAULT_TOPICS.depth: core.on_depth}[conn.topic](msg)
    assert len(outs) == 5
    np.testing.assert_allclose([o.result.frame.camera_height_m for o in outs], 0.7, atol=1e-9)
    last = [o for o in outs if o.markers is not None][-1]
    p = last.poses[0]["pose"]["pose"]["position"]
    assert np.linalg.norm(np.subtract([p["x"], p["y"], p["z"]], truth["first_step_w_m"])) < 0.05


def test_the_node_core_takes_the_camera_pose_from_tf(tmp_path):
    """/tf (map -> odom -> base_footprint) and /tf_static (base -> camera_link -> optical), as
    a robot publishes them: the same stair as from the pose topic, each frame's floor from
    base_footprint; depth frames wait for TF to reach their time."""
    pytest.importorskip("rosbags")
    from rosbags.highlevel import AnyReader

    from stairloc.cli import main
    from stairloc.inference.common.errors import InputError
    from stairloc.inference.pipeline import Pipeline
    from stairloc.inference.sequence import FolderSequence
    from stairloc.rosio import node as node_mod
    from stairloc.rosio.node import StairNodeCore
    from stairloc.rosio.write import DEFAULT_TOPICS, TF_FRAMES, write_bag

    seq = tmp_path / "approach"
    assert main(["synth", "--sequence", "approach", "--out", str(seq), "--n", "5"]) == 0
    truth = json.loads((seq / "truth.json").read_text())["stairs"][0]
    bag = write_bag(seq, tmp_path / "b.mcap.d", "ros2-mcap", poses="tf")
    with AnyReader([bag]) as reader:
        msgs = [(conn.topic, reader.deserialize(raw, conn.msgtype))
                for conn, _, raw in reader.messages()]
    core = StairNodeCore(Pipeline.open(), frame_id="map", tf_frames=(TF_FRAMES[0],
                                                                      TF_FRAMES[-1]),
                         tf_base="base_footprint")
    handlers = {DEFAULT_TOPICS.info: core.on_info, DEFAULT_TOPICS.rgb: core.on_colour,
                DEFAULT_TOPICS.depth: core.on_depth, "/tf": core.on_tf,
                "/tf_static": lambda m: core.on_tf(m, static=True)}
    # Images first: nothing can be done before TF comes.
    outs = []
    for topic in (DEFAULT_TOPICS.info, DEFAULT_TOPICS.rgb, DEFAULT_TOPICS.depth, "/tf_static",
                  "/tf"):
        for t, msg in msgs:
            if t == topic:
                outs += handlers[topic](msg)
        if topic == DEFAULT_TOPICS.depth:
            assert outs == [] and len(core._pending) == 5
    assert len(outs) == 5 and not core._pending
    heights = [o.result.frame.camera_height_m for o in outs]
    poses = [f.world_T_camera for f in FolderSequence(seq)]
    np.testing.assert_allclose(heights, [p[2, 3] for p in poses], atol=1e-6)  # floor z = 0
    last = [o for o in outs if o.markers is not None][-1]
    p = last.poses[0]["pose"]["pose"]["position"]
    assert np.linalg.norm(np.subtract([p["x"], p["y"], p["z"]], truth["first_step_w_m"])) < 0.05
    # The tree stays bounded: samples older than the horizon before the newest are dropped.
    edge = core._tf._edges["base_footprint"]
    newest = max(edge.times)
    for k in range(3):
        stamp = newest + node_mod.TF_HORIZON_S + 1.0 + k
        core._tf.add("odom", "base_footprint", stamp, np.eye(4))
        core._tf_newest = stamp
        core._tf.forget_before(stamp - node_mod.TF_HORIZON_S)
    assert len(edge.times) <= 4 and min(edge.times) >= newest
    # TF and a base pose together, or a base frame without TF: one line each.
    with pytest.raises(InputError, match="not both"):
        StairNodeCore(Pipeline.open(), tf_frames=("map", "cam"), base_T_camera=np.eye(4))
    with pytest.raises(InputError, match="tf_base: only with"):
        StairNodeCore(Pipeline.open(), tf_base="base_footprint")
