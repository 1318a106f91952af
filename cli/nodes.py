"""``stairloc nodes`` and ``stairloc run``: localize every frame of a sequence folder or a ROS bag
and fuse the estimates into stair nodes in the world frame
(:mod:`stairloc.inference.stair_nodes`). ``nodes`` writes one JSON; ``run`` an output folder
(every frame's result as JSON Lines, the nodes), written whole or not at all."""

from __future__ import annotations

import argparse
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from stairloc.cli.args import add_model_args, pipeline_from_args
from stairloc.inference.common.errors import InputError

_WORLD = "the poses' world (z up); metres, degrees"


#: The bag topics' flags and what each names.
_TOPIC_FLAGS = (
    ("--rgb-topic", "colour Image or CompressedImage (default: guessed from the encodings)"),
    ("--depth-topic", "depth aligned to the colour image (default: guessed, 'aligned' first)"),
    ("--info-topic", "the colour CameraInfo (default: the one beside the colour topic; unused "
                     "with --intrinsics)"),
    ("--pose-topic", "PoseStamped, PoseWithCovarianceStamped, TransformStamped or Odometry: "
                     "the colour optical frame's pose, world z up (default: none, nothing is "
                     "fused)"),
    ("--imu-topic", "sensor_msgs/Imu: gravity from its accelerometer for the frames without a "
                    "pose (e.g. /camera/imu; default: none)"),
)


def _add_source_args(p: argparse.ArgumentParser, source_flags: tuple[str, ...]) -> None:
    """The source (a sequence folder or a bag), its topics, the floor and depth units."""
    if source_flags == ("--source",):
        p.add_argument("--source", required=True, metavar="SEQ/|BAG|realsense[:SERIAL]",
                       help="a sequence folder (rgb/, depth/, intrinsics.yaml, poses.txt, "
                            "imu.txt), a ROS bag (a .bag file, or a ROS 2 bag folder; a "
                            "RealSense viewer recording is read in its own layout), or a "
                            "live RealSense camera (the [realsense] extra; no poses: frames "
                            "only, not fused)")
        p.add_argument("--frames", type=int, default=None,
                       help="a live camera: stop after this many frames (default: Ctrl-C)")
    else:
        src = p.add_mutually_exclusive_group(required=True)
        src.add_argument("--sequence", metavar="SEQ/",
                         help="intrinsics.yaml, rgb/<stem>, depth/<stem>.png, poses.txt (TUM), "
                              "imu.txt (timestamp qx qy qz qw)")
        src.add_argument("--bag", metavar="BAG",
                         help="a ROS 1 .bag or a ROS 2 bag folder (SQLite or MCAP), or a "
                              "RealSense viewer recording (.bag); needs the [ros] extra; the "
                              "topics below")
    for flag, what in _TOPIC_FLAGS:
        p.add_argument(flag, default=None, help=f"bags: {what}")
    p.add_argument("--tf", default=None, metavar="WORLD:CAMERA",
                   help="bags: the pose from the TF tree (/tf, /tf_static) instead of a pose "
                        "topic: frame CAMERA (the colour optical frame) in frame WORLD (z up), "
                        "e.g. map:camera_color_optical_frame")
    p.add_argument("--tf-base", default=None, metavar="FRAME",
                   help="bags, with --tf: the robot base's frame on the floor (e.g. "
                        "base_footprint); each frame's camera height is its height above it, "
                        "on whatever floor the robot is (unless --floor-z is given)")
    p.add_argument("--intrinsics", default=None, metavar="YAML",
                   help="bags: intrinsics instead of the camera info")
    p.add_argument("--floor-z", type=float, default=None, metavar="Z",
                   help="the floor's height in the poses' world frame (metres; gives each frame "
                        "its camera height, and so the direction from it; one floor for all "
                        "frames, so not where the robot climbs: see --base-to-camera, "
                        "--tf-base)")
    p.add_argument("--depth-scale", type=float, default=0.001,
                   help="metres per depth unit (default 0.001: millimetres)")
    p.add_argument("--base-to-camera", default=None, metavar="BASE_FROM_CAMERA.yaml",
                   help="the poses are the robot base's (its odometry, its origin on the "
                        "floor): each camera pose is the pose times this base_T_camera "
                        "(localize --extrinsics' YAML), its height above the base's floor "
                        "(unless --floor-z is given)")
    add_model_args(p)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("nodes", help="stair nodes from a sequence of RGB-D frames with poses")
    _add_source_args(p, ("--sequence", "--bag"))
    p.add_argument("--json", required=True, metavar="OUT.json")
    p.set_defaults(func=cmd_nodes)
    p = sub.add_parser("run", help="a sequence folder or a ROS bag -> an output folder: every "
                                   "frame's result (frames.jsonl) and the stair nodes")
    _add_source_args(p, ("--source",))
    p.add_argument("--out", required=True, metavar="DIR",
                   help="written as DIR.partial/, renamed to DIR/ when complete")
    p.add_argument("--vis", action="store_true",
                   help="also every frame's overlay, as DIR/vis/<stem>.jpg")
    p.set_defaults(func=cmd_run)
    p = sub.add_parser("ros2", help="a ROS 2 node: RGB-D frames and poses in, stair nodes out "
                                    "(MarkerArray, PoseWithCovarianceStamped; needs ROS 2)")
    p.add_argument("ros_args", nargs=argparse.REMAINDER,
                   help="after --, passed to ROS: stairloc ros2 -- --ros-args -p bundle:=DIR "
                        "-p floor_z:=0.0 (parameters: see docs/nodes.md)")
    p.set_defaults(func=cmd_ros2)


def open_source(path: str | Path, bag: bool, args: argparse.Namespace):
    """The frames of a sequence folder, or of a bag (``bag``) with the topics of ``args``."""
    from stairloc.inference.frames import read_extrinsics, read_intrinsics
    from stairloc.inference.sequence import CameraPosesFromBase, FolderSequence

    if not bag:
        seq = FolderSequence(path, args.depth_scale)
    elif is_realsense_recording(path, args):
        from stairloc.rosio.realsense_bag import RealSenseBagSequence

        given = [flag for flag, value in (("--intrinsics", args.intrinsics),
                                          ("--info-topic", args.info_topic),
                                          ("--pose-topic", args.pose_topic), ("--tf", args.tf),
                                          ("--imu-topic", args.imu_topic)) if value]
        if given:
            raise InputError(f"{path}: a RealSense recording brings its own intrinsics, "
                             f"extrinsics and IMU and has no pose: {', '.join(given)} not "
                             "used with it")
        seq = RealSenseBagSequence(path, args.depth_scale)
    else:
        from stairloc.rosio.bag import BagSequence, BagTopics

        topics = BagTopics(args.rgb_topic, args.depth_topic,
                           None if args.intrinsics else args.info_topic, args.pose_topic,
                           tf_frames(args.tf), args.tf_base, args.imu_topic)
        if args.tf_base and not args.tf:
            raise InputError("--tf-base: only with --tf WORLD:CAMERA")
        intr = read_intrinsics(args.intrinsics) if args.intrinsics else None
        seq = BagSequence(path, topics, intr, args.depth_scale)
    if getattr(args, "base_to_camera", None):
        seq = CameraPosesFromBase(seq, *read_extrinsics(args.base_to_camera))
    return seq


def tf_frames(spec: str | None) -> tuple[str, str] | None:
    """``--tf WORLD:CAMERA`` as (world, camera); an InputError unless it is two frame names."""
    if spec is None:
        return None
    world, sep, camera = spec.partition(":")
    if not sep or not world.strip() or not camera.strip() or ":" in camera:
        raise InputError(f"--tf: expected WORLD:CAMERA (two TF frame names, e.g. "
                         f"map:camera_color_optical_frame), got {spec!r}")
    return world.strip(), camera.strip()


def is_realsense_recording(path: str | Path, args: argparse.Namespace) -> bool:
    """A ROS 1 bag in the RealSense viewer's own layout (:mod:`stairloc.rosio.realsense_bag`),
    read as such unless colour or depth topics are named."""
    if Path(path).suffix != ".bag" or not Path(path).is_file() or args.rgb_topic \
            or args.depth_topic:
        return False
    from stairloc.rosio.bag import bag_topics
    from stairloc.rosio.realsense_bag import is_realsense_layout

    return is_realsense_layout(bag_topics(path))


def is_bag(path: str | Path) -> bool:
    """A ROS 1 bag file, or a ROS 2 bag folder (its metadata.yaml), rather than a sequence
    folder."""
    path = Path(path)
    return path.suffix == ".bag" or (path / "metadata.yaml").is_file()


def localize_and_fuse(seq, pipeline, tracker, floor_z: float | None
                      ) -> Iterator[tuple[Any, Any, Any]]:
    """(frame, result, node or None) for every frame of ``seq``: gravity from its pose (else
    its IMU orientation), the camera height above ``floor_z`` (world z), else above the frame's
    own floor (``SequenceFrame.floor_z``: a base pose's); frames with a pose are fused by
    ``tracker`` (a :class:`~stairloc.inference.stair_nodes.StairNodeTracker`) as they go. A
    frame whose detector finds nothing looks where the last localized flight was
    (``detector.carry_frames``; :mod:`~stairloc.inference.region_carry`)."""
    import sys

    from tqdm import tqdm

    from stairloc.inference.geometry.gravity import ground_frame_from_pose
    from stairloc.inference.region_carry import localize_carried, region_carry_for

    carry = region_carry_for(pipeline.config)
    for f in tqdm(seq, total=len(seq) or None, desc="frames", unit="frame",
                  disable=not sys.stderr.isatty()):
        frame = None
        if f.world_R_camera is not None:   # gravity from the pose or the IMU: world z up
            floor = floor_z if floor_z is not None else f.floor_z
            frame = ground_frame_from_pose(f.world_R_camera, f.world_T_camera, floor)
        result = localize_carried(pipeline, carry, f.rgb, f.depth, seq.intrinsics, frame,
                                  f.world_T_camera)
        node = (tracker.update(result.estimate, f.world_T_camera, f.time_s)
                if f.world_T_camera is not None else None)
        yield f, result, node


def _frame_summary(f, result, node) -> dict[str, Any]:
    return {"stem": f.stem, "time_s": f.time_s, "pose": f.world_T_camera is not None,
            "detected": result.detected, "reason": result.reason,
            "direction": result.estimate.direction if result.estimate else None,
            "gravity_source": result.frame.source if result.frame else None,
            "node": node.node_id if node is not None else None}


def _print_nodes(n_frames: int, n_detected: int, tracker, where: str) -> None:
    confirmed = tracker.confirmed
    print(f"{n_frames} frame(s), {n_detected} with a staircase; {len(confirmed)} confirmed "
          f"node(s) of {len(tracker.nodes)} -> {where}")
    for n in confirmed:
        p = ", ".join(f"{v:.2f}" for v in n.first_step_w)
        print(f"  node {n.node_id}: {n.direction}, first step ({p}) m, yaw {n.yaw_deg:.1f} deg, "
              f"{n.n_observations} observation(s)")


def cmd_nodes(args: argparse.Namespace) -> int:
    from stairloc import __version__
    from stairloc.inference.common.atomic import check_output_path, write_json_atomic

    check_output_path(args.json, "--json")
    from stairloc.inference.stair_nodes import StairNodeTracker

    seq = open_source(args.bag or args.sequence, bool(args.bag), args)
    pipeline = pipeline_from_args(args)
    tracker = StairNodeTracker()
    frames = [_frame_summary(*item)
              for item in localize_and_fuse(seq, pipeline, tracker, args.floor_z)]
    write_json_atomic(args.json, {"sequence": str(args.bag or args.sequence), "frames": frames,
                                  "nodes": [n.to_json() for n in tracker.nodes],
                                  "models": pipeline.models_record(), "world_frame": _WORLD,
                                  "stairloc_version": __version__})
    _print_nodes(len(frames), sum(f["detected"] for f in frames), tracker, args.json)
    return 0


def cmd_run(args: argparse.Namespace) -> int:
    import json
    import os
    import shutil

    from stairloc import __version__
    from stairloc.inference.stair_nodes import StairNodeTracker, observe

    out = Path(args.out)
    if out.exists():
        raise InputError(f"--out {out}: exists; a run is written only where nothing is")
    if not out.parent.is_dir():
        raise InputError(f"--out {out}: no folder {out.parent} to write it in")
    if str(args.source).startswith("realsense"):            # a live camera
        from stairloc.realsense.camera import open_realsense

        if args.frames is not None and args.frames <= 0:
            raise InputError(f"--frames: expected a positive number, got {args.frames}")
        seq = open_realsense(str(args.source), args.frames)
    else:
        seq = open_source(args.source, is_bag(args.source), args)
    pipeline = pipeline_from_args(args)
    partial = out.with_name(out.name + ".partial")
    shutil.rmtree(partial, ignore_errors=True)       # a run interrupted before
    partial.mkdir()
    n_frames = n_detected = 0
    tracker = StairNodeTracker()
    path, estimates = [], []
    live = str(args.source).startswith("realsense")
    with open(partial / "frames.jsonl", "w") as lines:
        for f, result, node in _until_interrupted(
                localize_and_fuse(seq, pipeline, tracker, args.floor_z), live):
            if f.world_T_camera is not None:
                path.append(f.world_T_camera[:2, 3].copy())
                if result.estimate is not None:
                    obs = observe(result.estimate, f.world_T_camera, f.time_s)
                    estimates.append((obs.first_step_w[:2], obs.direction))
            record = result.to_json()
            record.update({"stem": f.stem, "time_s": f.time_s,
                           "world_T_camera": (f.world_T_camera.tolist()
                                              if f.world_T_camera is not None else None),
                           "node": node.node_id if node is not None else None})
            lines.write(json.dumps(record) + "\n")
            if args.vis:
                _write_overlay(partial / "vis" / f"{f.stem}.jpg", f, result, seq.intrinsics)
            n_frames += 1
            n_detected += result.detected
    (partial / "nodes.json").write_text(json.dumps(
        {"nodes": [n.to_json() for n in tracker.nodes], "frames": n_frames,
         "frames_detected": n_detected, "frame": _WORLD, "source": str(args.source),
         "models": pipeline.models_record(), "stairloc_version": __version__}, indent=2))
    from stairloc.rosio.messages import node_markers, node_pose

    confirmed = tracker.confirmed
    last = max((n.last_seen_s for n in confirmed), default=0.0)
    (partial / "nodes_ros.json").write_text(json.dumps(
        {"poses": [node_pose(n, "world") for n in confirmed],
         "markers": node_markers(confirmed, "world", last)}, indent=1))
    _write_map(partial / "top_view.png", tracker, path, estimates, str(args.source))
    os.replace(partial, out)
    _print_nodes(n_frames, n_detected, tracker, str(out))
    return 0


def cmd_ros2(args: argparse.Namespace) -> int:
    from stairloc.rosio.node import main

    ros_args = list(args.ros_args)
    if ros_args[:1] == ["--"]:
        ros_args = ros_args[1:]
    return main(["stairloc", *ros_args])


def _write_map(path_png: Path, tracker, path: list, estimates: list, source: str) -> None:
    """``top_view.png``: the camera's path, every fused frame's first step and the confirmed
    nodes, in the world of the poses (:func:`~stairloc.inference.top_view.draw_map_view`)."""
    import cv2
    import numpy as np

    from stairloc.inference.common.atomic import write_bytes_atomic
    from stairloc.inference.top_view import STAIR_COLOURS, TopViewStair, draw_map_view
    from stairloc.rosio.messages import COLOURS

    # The markers' colours by direction, as BGR.
    by_direction = {d: tuple(int(255 * c) for c in rgba[2::-1]) for d, rgba in COLOURS.items()}
    nodes = [TopViewStair(f"node {n.node_id}: {n.direction}, {n.n_observations} frames",
                          (float(n.first_step_w[0]), float(n.first_step_w[1])), n.yaw_deg,
                          float(n.width_m or 1.0), STAIR_COLOURS[k % len(STAIR_COLOURS)],
                          run_m=n.run_m, n_steps=n.n_steps,
                          run_dir_xz=(float(n.away_w[0]), float(n.away_w[1])))
             for k, n in enumerate(tracker.confirmed)]
    img = draw_map_view(nodes, np.array(path).reshape(-1, 2),
                        [(float(p[0]), float(p[1]), by_direction.get(d, (120, 120, 120)))
                         for p, d in estimates], title=source[-60:])
    write_bytes_atomic(path_png, cv2.imencode(".png", img)[1].tobytes())


def _write_overlay(path: Path, f, result, intrinsics) -> None:
    """One frame's overlay (``localize --vis``'s drawing) as a JPEG."""
    import cv2

    from stairloc.inference.common.atomic import write_bytes_atomic
    from stairloc.inference.visualize import draw_overlay

    img = draw_overlay(f.rgb, result, intrinsics)
    write_bytes_atomic(path, cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 90])[1]
                       .tobytes())


def _until_interrupted(items: Iterator, live: bool) -> Iterator:
    """``items``; for a live camera, Ctrl-C ends them (the run so far is written whole)."""
    try:
        yield from items
    except KeyboardInterrupt:
        if not live:
            raise
        import logging

        logging.getLogger("stairloc").warning("interrupted: writing the frames so far")
