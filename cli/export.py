"""``stairloc export mlsd | detector | bundle``: models to single ONNX files, checked against torch,
and the verified bundle folder the robot loads (all need the [train] extra)."""

from __future__ import annotations

import argparse
from pathlib import Path

from stairloc.cli.args import needs_torch
from stairloc.inference.common.errors import InputError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("export", help="export models to ONNX (needs the [train] extra)")
    ex = p.add_subparsers(dest="what", required=True, metavar="WHAT")
    q = ex.add_parser("mlsd", help="official M-LSD-tiny weights -> one ONNX file")
    q.add_argument("--weights", required=True, metavar="PTH")
    q.add_argument("--out", required=True, metavar="FILE.onnx")
    q.add_argument("--img", type=int, default=512,
                   help="input size (default 512); with --dynamic, the size it is checked at")
    q.add_argument("--dynamic", action="store_true",
                   help="any multiple of 32 (the pipeline then sizes it per region, "
                        "lines.mlsd.min_input_size..input_size); bundles always export it so")
    q.set_defaults(func=cmd_export_mlsd)

    q = ex.add_parser("detector", help="a detector checkpoint -> one ONNX file")
    q.add_argument("--weights", required=True, metavar="CKPT.pt")
    q.add_argument("--out", required=True, metavar="FILE.onnx")
    q.add_argument("--img", type=int, default=None, help="default: the training size")
    q.add_argument("--dynamic", action="store_true", help="dynamic batch and image size")
    q.set_defaults(func=cmd_export_detector)

    q = ex.add_parser("bundle", help="detector + lines + config -> one verified bundle folder")
    q.add_argument("--detector", required=True, metavar="CKPT.pt|BUNDLE/",
                   help="a checkpoint to export, or a bundle whose detector is copied as it is "
                        "('default': the default bundle's, e.g. to add M-LSD to it)")
    q.add_argument("--mlsd", default=None, metavar="WEIGHTS.pth",
                   help="official M-LSD-tiny weights (default: the weight-free LSD backend)")
    q.add_argument("--out", required=True, metavar="BUNDLE/")
    q.add_argument("--img", type=int, default=None, help="detector input (default: training)")
    q.add_argument("--int8", action="store_true",
                   help="add int8 models (static quantisation; needs --calib); default then")
    q.add_argument("--calib", default=None, metavar="IMAGES_DIR",
                   help="calibration and parity images (a few dozen typical frames)")
    q.add_argument("--half", action="store_true", help="add fp16 models for GPU providers")
    q.add_argument("--dynamic", action="store_true", help="detector with dynamic input size")
    q.add_argument("--config", default=None, metavar="PIPELINE.yaml",
                   help="pipeline config to ship (default: the packaged one)")
    q.add_argument("--requantize", action="store_true",
                   help="with a bundle as --detector and --int8 --calib: make its int8 detector "
                        "anew from its fp32 one (else it is copied as it is)")
    q.set_defaults(func=cmd_export_bundle)


def cmd_export_mlsd(args: argparse.Namespace) -> int:
    needs_torch()
    from stairloc.export.mlsd import export_mlsd

    report = export_mlsd(args.weights, args.out, args.img, dynamic=args.dynamic)
    print(f"wrote {report.path}: onnxruntime vs torch max abs diff {report.max_abs_diff:.2e} "
          f"({report.relative_diff:.1e} of the output range; centre logits "
          f"{report.max_abs_diff_center:.2e}); {report.segments_onnx} segments on the test "
          f"pattern, end points within {report.max_endpoint_diff_px:.4f} px")
    return 0


def cmd_export_detector(args: argparse.Namespace) -> int:
    needs_torch()
    from stairloc.export.detector import export_detector

    report = export_detector(args.weights, args.out, args.img, args.dynamic)
    names = ", ".join(report.names[:6]) + (", ..." if len(report.names) > 6 else "")
    print(f"wrote {report.path}: input {report.img}x{report.img}, {len(report.names)} classes "
          f"({names}); onnxruntime vs torch: scores {report.max_abs_diff_scores:.1e}, boxes "
          f"{report.max_abs_diff_boxes_px:.1e} px; the same candidates above conf 0.25 "
          f"({report.detections} detection(s) on the check images)")
    return 0


def cmd_export_bundle(args: argparse.Namespace) -> int:
    needs_torch()
    from stairloc.export.bundle import bundle_summary, export_bundle
    from stairloc.inference.bundle import default_bundle

    if args.detector == "default":
        args.detector = default_bundle()
        if args.detector is None:
            raise InputError("--detector default: this install has no default bundle "
                             "(make models builds one)")
    manifest = export_bundle(args.detector, args.out, args.mlsd, args.img, args.int8, args.calib,
                             args.half, args.dynamic, args.config, requantize=args.requantize)
    print(f"wrote bundle {args.out}: {bundle_summary(manifest)}; parity in "
          f"{Path(args.out) / 'parity.json'}")
    return 0
