"""``stairloc synth``: render synthetic RGB-D staircases with exact truth into a dataset folder."""

from __future__ import annotations

import argparse
import sys

from stairloc.cli.args import add_sensor_arg, positive
from stairloc.inference.common.errors import InputError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("synth", help="render synthetic RGB-D staircases with exact truth")
    p.add_argument("--config", default=None, metavar="configs/synth/NAME.yaml",
                   help="synth config: a YAML path, or a packaged name (indoor, outdoor)")
    p.add_argument("--sequence", default=None,
                   choices=("approach", "walk-by", "corridor", "turn", "climb"),
                   help="instead of single frames: a sequence folder with exact poses "
                        "(poses.txt, TUM format) and truth.json, for stairloc nodes (climb: "
                        "up to a flight, then from its landing looking back down)")
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument("--bag", default=None, metavar="OUT.bag|OUT_DIR",
                   help="with --sequence: also write it as a ROS bag (RealSense and pose "
                        "topics; .bag: ROS 1, else a ROS 2 MCAP folder; needs the [ros] extra)")
    p.add_argument("--bag-imu", action="store_true",
                   help="the bag also holds an IMU at rest (/camera/imu, a RealSense's axes), "
                        "for stairloc nodes --imu-topic")
    p.add_argument("--bag-poses", choices=("topic", "tf"), default="topic",
                   help="the bag's camera poses: a PoseStamped topic (default) or a robot's TF "
                        "tree (map -> odom -> base_footprint -> camera_link -> "
                        "camera_color_optical_frame on /tf and /tf_static)")
    p.add_argument("--n", type=int, default=10, help="frames to render (default 10)")
    p.add_argument("--seed", type=int, default=0, help="seed of the first frame (then +1 each)")
    p.add_argument("--val-fraction", type=float, default=0.1,
                   help="share of frames in the YOLO dataset's val split (default 0.1)")
    p.add_argument("--no-pcd", action="store_true", help="do not write point clouds")
    add_sensor_arg(p)
    p.set_defaults(func=cmd_synth)


def cmd_synth(args: argparse.Namespace) -> int:

    from tqdm import tqdm

    from stairloc.data.synth.render import render_scene
    from stairloc.data.synth.scene import find_synth_config, load_synth_config, sample_scene
    from stairloc.data.synth.writers import DatasetWriter
    from stairloc.inference.common.dataclass_config import plain_mapping

    positive(args.n, "--n")
    if args.sequence:
        from stairloc.data.synth.sequence import write_sequence

        truth = write_sequence(args.out, args.sequence, args.n, seed=args.seed,
                               sensor=args.sensor or "exact")
        flights = "; ".join(f"{s['direction']}, first step "
                            f"{[round(v, 3) for v in s['first_step_w_m']]} m (world)"
                            for s in truth["stairs"]) or "none (stair-free)"
        print(f"{args.n} frame(s) of '{args.sequence}' -> {args.out} (rgb/ depth/ poses.txt "
              f"truth.json); the flight: {flights}")
        if args.bag:
            import numpy as np

            from stairloc.rosio.write import write_bag

            fmt = "ros1" if str(args.bag).endswith(".bag") else "ros2-mcap"
            imu = np.eye(3) if args.bag_imu else None
            print(f"-> {write_bag(args.out, args.bag, fmt, poses=args.bag_poses, camera_R_imu=imu)}"
                  f" ({fmt})")
        return 0
    if args.bag or args.bag_imu:
        raise InputError("--bag, --bag-imu: only with --sequence")
    if args.config is None:
        raise InputError("--config: give a synth config (or --sequence for a sequence)")
    if not 0 <= args.val_fraction < 1:
        raise InputError(f"--val-fraction: expected a fraction in [0, 1), got {args.val_fraction}")
    cfg = load_synth_config(args.config, args.sensor)
    # Draw (and so validate) the first scene before anything is written.
    first = sample_scene(cfg, args.seed)
    writer = DatasetWriter(args.out, args.val_fraction, pcd=not args.no_pcd)
    for k in tqdm(range(args.n), desc="synth", unit="frame", disable=not sys.stderr.isatty()):
        scene = first if k == 0 else sample_scene(cfg, args.seed + k)
        writer.write(k, render_scene(scene), args.seed + k)
    writer.close({"config_file": str(find_synth_config(args.config)), "seed": args.seed,
                  "n": args.n, "sensor": cfg.sensor.model,
                  "synth": plain_mapping(cfg)})
    print(f"{args.n} frame(s) -> {args.out} (rgb/ depth/ gt/ lines/ yolo/"
          f"{'' if args.no_pcd else ' pcd/'})")
    return 0
