"""``stairloc nodes``: localize every frame of a sequence folder or a ROS bag and fuse the
estimates into stair nodes in the world frame (:mod:`stairloc.inference.stair_nodes`)."""

from __future__ import annotations

import argparse

from stairloc.cli.args import add_model_args, pipeline_from_args


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("nodes", help="stair nodes from a sequence of RGB-D frames with poses")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--sequence", metavar="SEQ/",
                     help="intrinsics.yaml, rgb/<stem>, depth/<stem>.png, poses.txt (TUM), "
                        "imu.txt (timestamp qx qy qz qw)")
    src.add_argument("--bag", metavar="BAG",
                     help="a ROS 1 .bag or a ROS 2 bag folder (SQLite or MCAP); needs the [ros] "
                          "extra; the topics below")
    p.add_argument("--rgb-topic", default=None,
                   help="colour Image or CompressedImage (default: guessed from the encodings)")
    p.add_argument("--depth-topic", default=None,
                   help="depth aligned to the colour image (default: guessed, 'aligned' first)")
    p.add_argument("--info-topic", default=None,
                   help="the colour CameraInfo (default: the one beside the colour topic; "
                        "unused with --intrinsics)")
    p.add_argument("--pose-topic", default=None,
                   help="PoseStamped, PoseWithCovarianceStamped, TransformStamped or Odometry: "
                        "the colour optical frame's pose, world z up (default: none, nothing "
                        "is fused)")
    p.add_argument("--intrinsics", default=None, metavar="YAML",
                   help="with --bag: intrinsics instead of the camera info")
    p.add_argument("--floor-z", type=float, default=None, metavar="Z",
                   help="the floor's height in the poses' world frame (metres; gives each frame "
                        "its camera height, and so the direction from it)")
    p.add_argument("--depth-scale", type=float, default=0.001,
                   help="metres per depth unit (default 0.001: millimetres)")
    add_model_args(p)
    p.add_argument("--json", required=True, metavar="OUT.json")
    p.set_defaults(func=cmd_nodes)


def cmd_nodes(args: argparse.Namespace) -> int:
    import sys

    import numpy as np
    from tqdm import tqdm

    from stairloc import __version__
    from stairloc.inference.common.atomic import check_output_path, write_json_atomic
    from stairloc.inference.geometry.gravity import ground_frame_from_gravity
    from stairloc.inference.sequence import FolderSequence
    from stairloc.inference.stair_nodes import StairNodeTracker

    check_output_path(args.json, "--json")
    if args.bag:
        from stairloc.inference.frames import read_intrinsics
        from stairloc.rosio.bag import BagSequence, BagTopics

        topics = BagTopics(args.rgb_topic, args.depth_topic,
                           None if args.intrinsics else args.info_topic, args.pose_topic)
        intr = read_intrinsics(args.intrinsics) if args.intrinsics else None
        seq = BagSequence(args.bag, topics, intr, args.depth_scale)
    else:
        seq = FolderSequence(args.sequence, args.depth_scale)
    pipeline = pipeline_from_args(args)
    tracker = StairNodeTracker()
    frames = []
    for f in tqdm(seq, total=len(seq), desc="nodes", unit="frame",
                  disable=not sys.stderr.isatty()):
        frame = None
        if f.world_R_camera is not None:   # gravity from the pose or the IMU: world z up
            height, source = None, "imu"
            if f.world_T_camera is not None:          # and the camera height from the pose
                source = "pose"
                if args.floor_z is not None:
                    height = float(f.world_T_camera[2, 3]) - args.floor_z
            frame = ground_frame_from_gravity(f.world_R_camera.T @ np.array([0.0, 0.0, -1.0]),
                                              height, source)
        result = pipeline.localize(f.rgb, f.depth, seq.intrinsics, frame=frame)
        node = (tracker.update(result.estimate, f.world_T_camera, f.time_s)
                if f.world_T_camera is not None else None)
        frames.append({"stem": f.stem, "time_s": f.time_s, "pose": f.world_T_camera is not None,
                       "detected": result.detected, "reason": result.reason,
                       "direction": result.estimate.direction if result.estimate else None,
                       "gravity_source": result.frame.source if result.frame else None,
                       "node": node.node_id if node is not None else None})
    nodes = [n.to_json() for n in tracker.nodes]
    write_json_atomic(args.json, {"sequence": str(args.bag or args.sequence), "frames": frames,
                                  "nodes": nodes, "models": pipeline.models_record(),
                                  "world_frame": "the poses' (z up); metres, degrees",
                                  "stairloc_version": __version__})
    confirmed = tracker.confirmed
    print(f"{len(frames)} frame(s), {sum(f['detected'] for f in frames)} with a staircase; "
          f"{len(confirmed)} confirmed node(s) of {len(nodes)} -> {args.json}")
    for n in confirmed:
        p = ", ".join(f"{v:.2f}" for v in n.first_step_w)
        print(f"  node {n.node_id}: {n.direction}, first step ({p}) m, yaw {n.yaw_deg:.1f} deg, "
              f"{n.n_observations} observation(s)")
    return 0
