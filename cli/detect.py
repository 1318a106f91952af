"""``stairloc detect``: the stair detector's boxes on an image or a folder, from an ONNX model or
a torch checkpoint (:mod:`stairloc.cli.detect_images`)."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("detect", help="stair boxes in images (a checkpoint or an ONNX model)")
    p.add_argument("--weights", required=True, metavar="CKPT.pt|MODEL.onnx")
    p.add_argument("--source", required=True, metavar="IMG|DIR")
    p.add_argument("--img", type=int, default=None,
                   help="input size (default: the model's training or export size)")
    p.add_argument("--conf", type=float, default=0.25)
    p.add_argument("--iou", type=float, default=0.45)
    p.add_argument("--device", default="cpu", help="for .pt weights: cpu, cuda, cuda:N")
    p.add_argument("--json", required=True, metavar="OUT.json")
    p.add_argument("--vis", default=None, metavar="DIR", help="write images with boxes here")
    p.set_defaults(func=cmd_detect)


def cmd_detect(args: argparse.Namespace) -> int:
    from stairloc.cli.detect_images import detect_images
    from stairloc.inference.frames import image_files

    n_images, n_boxes = detect_images(args.weights, image_files(args.source), args.img,
                                      args.conf, args.iou, args.json, args.vis, args.device)
    print(f"{n_boxes} box(es) in {n_images} image(s) -> {args.json}")
    return 0
