"""``stairloc localize`` (one RGB-D frame) and ``stairloc lines`` (a line model's raw segments)."""

from __future__ import annotations

import argparse
import json
import sys

from stairloc import __version__
from stairloc.cli.args import (
    add_bundle_args,
    add_frame_args,
    add_model_args,
    frame_from_args,
    pipeline_from_args,
)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("localize", help="localize a staircase in one RGB-D frame")
    p.add_argument("--rgb", required=True, help="colour image")
    p.add_argument("--depth", required=True,
                   help="aligned depth: 16-bit PNG (units of --depth-scale), .npy (metres), or a "
                        "camera-frame point cloud (.pcd, .ply; metres)")
    p.add_argument("--intrinsics", default=None, metavar="CAM.yaml",
                   help="fx fy cx cy width height, or a ROS camera_info YAML (optional for an "
                        "organised point cloud, which gives its own)")
    p.add_argument("--depth-scale", type=float, default=0.001,
                   help="metres per depth unit of a PNG (default 0.001: millimetres)")
    p.add_argument("--roi", default=None, metavar="X0,Y0,X1,Y1",
                   help="region of interest in pixels (x1, y1 exclusive); overrides --detector")
    add_model_args(p)
    add_frame_args(p)
    p.add_argument("--json", default=None, metavar="OUT.json", help="write the result here")
    p.add_argument("--vis", default=None, metavar="OUT.png", help="write an overlay image here")
    p.add_argument("--vis-3d", default=None, metavar="OUT.ply|OUT.pcd",
                   help="write the region's depth as a coloured point cloud with the estimate's "
                        "nosings and stair frame (camera frame, metres)")
    p.add_argument("--top-view", default=None, metavar="OUT.png",
                   help="write the ground seen from above here: the estimate over the region's "
                        "depth")
    p.set_defaults(func=cmd_localize)

    p = sub.add_parser("lines", help="line segments of images, for debugging a line model")
    p.add_argument("--source", required=True, metavar="IMG|DIR")
    p.add_argument("--lines", default=None, metavar="MLSD.onnx|lsd")
    add_bundle_args(p)
    p.add_argument("--roi", default=None, metavar="X0,Y0,X1,Y1")
    p.add_argument("--config", default=None)
    p.add_argument("--threads", type=int, default=None)
    p.add_argument("--json", required=True, metavar="OUT.json")
    p.add_argument("--vis", default=None, metavar="OUT.png|DIR",
                   help="draw the segments: an image for one --source image, a folder of "
                        "<name>.png for a folder")
    p.set_defaults(func=cmd_lines)


def cmd_localize(args: argparse.Namespace) -> int:
    from stairloc.inference.common.atomic import write_json_atomic
    from stairloc.inference.frames import (
        check_frame,
        parse_roi,
        read_depth_and_intrinsics,
        read_rgb,
    )

    _check_outputs(args)                # every output before any work
    rgb = read_rgb(args.rgb)
    depth, intr = read_depth_and_intrinsics(args.depth, args.intrinsics, args.depth_scale)
    check_frame(rgb, depth, intr, (f"--rgb {args.rgb}", f"--depth {args.depth}",
                                   f"--intrinsics {args.intrinsics}" if args.intrinsics
                                   else f"the intrinsics fitted to --depth {args.depth}"))
    roi = parse_roi(args.roi, rgb.shape[1], rgb.shape[0]) if args.roi is not None else None
    pipeline = pipeline_from_args(args)
    result = pipeline.localize(rgb, depth, intr, frame=frame_from_args(args), roi=roi)
    record = result.to_json()
    record["models"] = pipeline.models_record()
    record["inputs"] = {"rgb": str(args.rgb), "depth": str(args.depth),
                        "intrinsics": str(args.intrinsics) if args.intrinsics else None}
    if not args.intrinsics:  # fitted to the organised cloud's pixel grid
        record["inputs"]["intrinsics_fitted"] = {k: getattr(intr, k) for k in
                                                 ("fx", "fy", "cx", "cy", "width", "height")}
    if args.json:
        write_json_atomic(args.json, record)
    _write_views(args, rgb, depth, intr, result)
    if not args.json:
        print(json.dumps(record, indent=2))
    elif result.detected:
        e = result.estimate
        print(f"stair {e.direction}: first step {[round(v, 3) for v in e.first_step_m]} m, "
              f"yaw {e.yaw_deg:.1f} deg, {e.n_steps} step(s) [{result.line_backend}]")
    else:
        print(f"no stair: {result.reason} [{result.line_backend}]")
    return 0


def _check_outputs(args: argparse.Namespace) -> None:
    """A one-line error now for any output that cannot be written, so none is written half."""
    from pathlib import Path

    from stairloc.inference.common.atomic import check_output_path
    from stairloc.inference.common.errors import InputError

    for flag, out in (("--json", args.json), ("--vis", args.vis), ("--top-view", args.top_view),
                      ("--vis-3d", args.vis_3d)):
        if out:
            check_output_path(out, flag)
    if args.vis_3d and Path(args.vis_3d).suffix.lower() not in (".ply", ".pcd"):
        raise InputError(f"--vis-3d {args.vis_3d}: expected a .ply or .pcd file name")


def _write_views(args: argparse.Namespace, rgb, depth, intr, result) -> None:
    """The overlay (--vis), the 3D view (--vis-3d) and the top view (--top-view) asked for."""
    from stairloc.inference.common.atomic import write_bytes_atomic
    from stairloc.inference.visualize import draw_overlay, encode_png

    if args.vis:
        write_bytes_atomic(args.vis, encode_png(draw_overlay(rgb, result, intr)))
    if args.vis_3d:
        from stairloc.inference.clouds import cloud_bytes
        from stairloc.inference.scene_cloud import scene_cloud

        write_bytes_atomic(args.vis_3d, cloud_bytes(args.vis_3d,
                                                    *scene_cloud(rgb, depth, intr, result)))
    if args.top_view:
        from stairloc.inference.top_view import frame_top_view

        write_bytes_atomic(args.top_view, encode_png(frame_top_view(result, depth, intr)))


def cmd_lines(args: argparse.Namespace) -> int:
    from pathlib import Path

    from tqdm import tqdm

    from stairloc.inference.common.atomic import (
        check_output_path,
        write_bytes_atomic,
        write_json_atomic,
    )
    from stairloc.inference.common.errors import InputError
    from stairloc.inference.config import load_config
    from stairloc.inference.frames import image_files, parse_roi, read_rgb
    from stairloc.inference.lines.base import detect_in_roi
    from stairloc.inference.pipeline import make_line_detector
    from stairloc.inference.visualize import draw_segments, encode_png

    files = image_files(args.source, "--source")
    check_output_path(args.json, "--json")
    vis_dir = None
    if args.vis:
        if Path(args.source).is_dir():
            vis_dir = Path(args.vis)
            if vis_dir.exists() and not vis_dir.is_dir():
                raise InputError(f"--vis {args.vis}: --source is a folder, so --vis must be a "
                                 "folder (one image per source image), and this is a file")
            try:
                vis_dir.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise InputError(f"--vis {args.vis}: cannot make this folder ({exc.strerror})"
                                 ) from None
        else:
            check_output_path(args.vis, "--vis")
    if args.bundle:
        detector = pipeline_from_args(args, detector=False).lines
    else:
        cfg = load_config(args.config)
        detector = make_line_detector(args.lines or cfg.lines.backend, cfg, args.threads)
    images = []
    for path in tqdm(files, desc="lines", unit="img", disable=not sys.stderr.isatty()):
        rgb = read_rgb(path)
        roi = parse_roi(args.roi, rgb.shape[1], rgb.shape[0]) if args.roi is not None else None
        seg = detect_in_roi(detector, rgb, roi)
        if args.vis:
            out = vis_dir / f"{path.stem}.png" if vis_dir is not None else args.vis
            write_bytes_atomic(out, encode_png(draw_segments(
                rgb, seg, roi, f"{len(seg)} segments [{detector.name}] {path.name}")))
        images.append({"file": path.name, "width": rgb.shape[1], "height": rgb.shape[0],
                       "roi": list(roi) if roi else None,
                       "segments_xyxy": [[round(float(v), 3) for v in s] for s in seg.xyxy],
                       "scores": [round(float(v), 5) for v in seg.scores]})
    write_json_atomic(args.json, {"line_backend": detector.name, "images": images,
                                  "stairloc_version": __version__})
    total = sum(len(i["scores"]) for i in images)
    print(f"{total} segments in {len(images)} image(s) [{detector.name}] -> {args.json}"
          + (f", drawn in {args.vis}" if args.vis else ""))
    return 0
