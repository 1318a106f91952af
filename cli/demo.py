"""``stairloc demo`` (``make demo``): synthetic staircases localized by the default bundle, each
estimate printed beside the scene's truth (:mod:`stairloc.cli.demo_scenes`)."""

from __future__ import annotations

import argparse

from stairloc.cli.args import add_bundle_args, pipeline_from_args


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="render synthetic RGB-D staircases, localize, compare")
    p.add_argument("--out", default="runs/demo", help="output folder (default runs/demo)")
    p.add_argument("--lines", default=None, metavar="MLSD.onnx|lsd")
    add_bundle_args(p)
    p.add_argument("--config", default=None)
    p.add_argument("--threads", type=int, default=None)
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=cmd_demo)


def cmd_demo(args: argparse.Namespace) -> int:
    from stairloc.cli.demo_scenes import format_table, run_demo

    pipeline = pipeline_from_args(args, detector=False)
    rows = run_demo(args.out, pipeline, seed=args.seed)
    print(f"line backend: {pipeline.lines.name}; frames, overlays and results.json in {args.out}")
    print(format_table(rows))
    return 0
