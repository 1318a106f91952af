"""``stairloc detect``: the stair detector's boxes on an image or a folder, from an ONNX model or
a torch checkpoint (:mod:`stairloc.cli.detect_images`)."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("detect", help="stair boxes in images (a checkpoint or an ONNX model)")
    p.add_argument("--weights", required=True, metavar="CKPT.pt|MODEL.onnx")
    p.add_argument("--source", required=True, metavar="IMG|DIR|VIDEO",
                   help="an image, a folder of images, or a video (.mp4, .mov, .avi, .mkv, "
                        ".webm)")
    p.add_argument("--vid-stride", type=int, default=1, metavar="N",
                   help="for a video: every N-th frame")
    p.add_argument("--img", type=int, default=None,
                   help="input size (default: the model's training or export size)")
    p.add_argument("--conf", type=float, default=0.25)
    p.add_argument("--iou", type=float, default=0.45)
    p.add_argument("--device", default="cpu", help="for .pt weights: cpu, cuda, cuda:N")
    p.add_argument("--json", required=True, metavar="OUT.json")
    p.add_argument("--vis", default=None, metavar="DIR",
                   help="write images with boxes here (for a video: DIR/<name>.mp4)")
    p.set_defaults(func=cmd_detect)


def cmd_detect(args: argparse.Namespace) -> int:
    from pathlib import Path

    from stairloc.cli.detect_images import detect_images, detect_video
    from stairloc.inference.common.atomic import check_output_path
    from stairloc.inference.frames import image_files, is_video

    check_output_path(args.json, "--json")
    if is_video(args.source):
        n_frames, n_boxes = detect_video(args.weights, Path(args.source), args.img, args.conf,
                                         args.iou, args.json, args.vis, args.device,
                                         args.vid_stride)
        vis = f", drawn in {Path(args.vis) / (Path(args.source).stem + '.mp4')}" if args.vis else ""
        print(f"{n_boxes} box(es) in {n_frames} frame(s) -> {args.json}{vis}")
        return 0
    n_images, n_boxes = detect_images(args.weights, image_files(args.source), args.img,
                                      args.conf, args.iou, args.json, args.vis, args.device)
    print(f"{n_boxes} box(es) in {n_images} image(s) -> {args.json}")
    return 0
