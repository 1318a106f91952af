"""The ``stairloc`` command line.

User mistakes (bad files, fields, arguments) print ``stairloc: error: ...`` on one line and exit
with status 2; a frame without a staircase is a normal result (exit 0, ``"detected": false``).
Commands that need torch (export) import it only when run.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from stairloc import __version__
from stairloc.inference.errors import InputError, StairlocError

log = logging.getLogger("stairloc")



def _frame_from_args(args: argparse.Namespace):
    from stairloc.inference.frames import parse_vector, read_extrinsics
    from stairloc.inference.geometry.gravity import (
        ground_frame_from_extrinsics,
        ground_frame_from_gravity,
    )

    given = [n for n, v in (("--gravity", args.gravity), ("--extrinsics", args.extrinsics),
                            ("--imu", args.imu)) if v]
    if len(given) > 1:
        raise InputError(f"{' and '.join(given)} all set the gravity: give one")
    if args.imu:
        from stairloc.inference.geometry.gravity import ground_frame_from_imu

        return ground_frame_from_imu(parse_vector(args.imu, 4, "--imu"), args.camera_height)
    if args.extrinsics:
        T, base_height = read_extrinsics(args.extrinsics)
        frame = ground_frame_from_extrinsics(T, base_height)
        if args.camera_height is not None:
            frame = ground_frame_from_gravity(frame.gravity, args.camera_height)
        return frame
    gravity = parse_vector(args.gravity, 3, "--gravity") if args.gravity else (0.0, 1.0, 0.0)
    return ground_frame_from_gravity(gravity, args.camera_height)


def _make_pipeline(args: argparse.Namespace, detector: bool = True):
    """The pipeline of an inference command: from --bundle, else from --config/--lines/
    --detector."""
    from stairloc.inference.bundle import default_bundle
    from stairloc.inference.pipeline import Pipeline

    bundle = getattr(args, "bundle", None)
    if bundle and detector and getattr(args, "detector", None):
        raise InputError("--bundle and --detector both give a detector: give one")
    if not bundle and not getattr(args, "detector", None) and not args.lines:
        bundle = default_bundle()  # None until the project ships one (make models)
    if bundle:
        return Pipeline.from_bundle(bundle, args.precision, args.threads, args.config,
                                    args.lines)
    return Pipeline.from_files(args.config, args.lines,
                               getattr(args, "detector", None) if detector else None,
                               args.threads)


def _models_record(pipeline) -> dict:
    out = {"lines": pipeline.lines.name,
           "detector": str(pipeline.detector.path) if pipeline.detector else None}
    if pipeline.bundle is not None:
        out.update(bundle=str(pipeline.bundle.root), precision=pipeline.bundle.precision)
    return out


def cmd_localize(args: argparse.Namespace) -> int:
    from stairloc.inference.atomic import write_bytes_atomic, write_json_atomic
    from stairloc.inference.frames import parse_roi, read_depth, read_intrinsics, read_rgb
    from stairloc.inference.visualize import draw_overlay, encode_png

    rgb = read_rgb(args.rgb)
    depth = read_depth(args.depth, args.depth_scale)
    intr = read_intrinsics(args.intrinsics)
    roi = parse_roi(args.roi, rgb.shape[1], rgb.shape[0]) if args.roi else None
    frame = _frame_from_args(args)
    pipeline = _make_pipeline(args)
    result = pipeline.localize(rgb, depth, intr, frame=frame, roi=roi)
    record = result.to_json()
    record["models"] = _models_record(pipeline)
    record["inputs"] = {"rgb": str(args.rgb), "depth": str(args.depth),
                        "intrinsics": str(args.intrinsics)}
    if args.json:
        write_json_atomic(args.json, record)
    if args.vis:
        write_bytes_atomic(args.vis, encode_png(draw_overlay(rgb, result, intr)))
    if not args.json:
        print(json.dumps(record, indent=2))
    elif result.detected:
        e = result.estimate
        print(f"stair {e.direction}: first step {[round(v, 3) for v in e.first_step_m]} m, "
              f"yaw {e.yaw_deg:.1f} deg, {e.n_steps} step(s) [{result.line_backend}]")
    else:
        print(f"no stair: {result.reason} [{result.line_backend}]")
    return 0


def cmd_lines(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from stairloc.inference.atomic import write_json_atomic
    from stairloc.inference.config import load_config
    from stairloc.inference.frames import image_files, parse_roi, read_rgb
    from stairloc.inference.lines.base import detect_in_roi
    from stairloc.inference.pipeline import make_line_detector

    if args.bundle:
        detector = _make_pipeline(args, detector=False).lines
    else:
        cfg = load_config(args.config)
        detector = make_line_detector(args.lines or cfg.lines.backend, cfg, args.threads)
    images = []
    for path in tqdm(image_files(args.source), desc="lines", unit="img",
                     disable=not sys.stderr.isatty()):
        rgb = read_rgb(path)
        roi = parse_roi(args.roi, rgb.shape[1], rgb.shape[0]) if args.roi else None
        seg = detect_in_roi(detector, rgb, roi)
        images.append({"file": path.name, "width": rgb.shape[1], "height": rgb.shape[0],
                       "roi": list(roi) if roi else None,
                       "segments_xyxy": [[round(float(v), 3) for v in s] for s in seg.xyxy],
                       "scores": [round(float(v), 5) for v in seg.scores]})
    write_json_atomic(args.json, {"line_backend": detector.name, "images": images,
                                  "stairloc_version": __version__})
    total = sum(len(i["scores"]) for i in images)
    print(f"{total} segments in {len(images)} image(s) [{detector.name}] -> {args.json}")
    return 0


def _needs_torch() -> None:
    """Commands that train or export need the [train] extra; say so instead of a traceback.
    (Only looked up, never imported here: inference/ stays torch-free.)"""
    import importlib.util

    try:
        found = importlib.util.find_spec("torch") is not None
    except (ImportError, ValueError):
        found = False
    if not found:
        raise StairlocError("this command needs torch: pip install 'stairloc[train]'")


def cmd_export_mlsd(args: argparse.Namespace) -> int:
    _needs_torch()
    from stairloc.export.mlsd import export_mlsd

    report = export_mlsd(args.weights, args.out, args.img)
    print(f"wrote {report.path}: onnxruntime vs torch max abs diff {report.max_abs_diff:.2e} "
          f"({report.relative_diff:.1e} of the output range; centre logits "
          f"{report.max_abs_diff_center:.2e}); {report.segments_onnx} segments on the test "
          f"pattern, end points within {report.max_endpoint_diff_px:.4f} px")
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    from stairloc.data.synth.demo import format_table, run_demo

    pipeline = _make_pipeline(args, detector=False)
    rows = run_demo(args.out, pipeline, seed=args.seed)
    print(f"line backend: {pipeline.lines.name}; frames, overlays and results.json in {args.out}")
    print(format_table(rows))
    return 0


def cmd_synth(args: argparse.Namespace) -> int:
    import dataclasses

    from tqdm import tqdm

    from stairloc.data.synth.render import render_scene
    from stairloc.data.synth.scene import find_synth_config, load_synth_config, sample_scene
    from stairloc.data.synth.writers import DatasetWriter

    if args.n <= 0:
        raise InputError(f"--n: expected a positive number of frames, got {args.n}")
    if not 0 <= args.val_fraction < 1:
        raise InputError(f"--val-fraction: expected a fraction in [0, 1), got {args.val_fraction}")
    cfg = load_synth_config(args.config)
    # Draw (and so validate) the first scene before anything is written.
    first = sample_scene(cfg, args.seed)
    writer = DatasetWriter(args.out, args.val_fraction, pcd=not args.no_pcd)
    for k in tqdm(range(args.n), desc="synth", unit="frame", disable=not sys.stderr.isatty()):
        scene = first if k == 0 else sample_scene(cfg, args.seed + k)
        writer.write(k, render_scene(scene), args.seed + k)
    writer.close({"config_file": str(find_synth_config(args.config)), "seed": args.seed,
                  "n": args.n, "synth": _jsonable(dataclasses.asdict(cfg))})
    print(f"{args.n} frame(s) -> {args.out} (rgb/ depth/ gt/ lines/ yolo/"
          f"{'' if args.no_pcd else ' pcd/'})")
    return 0


def _jsonable(obj):
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    return obj


def cmd_bench_localization(args: argparse.Namespace) -> int:
    import itertools

    from stairloc.benchmarks.localization import BenchSpec, Variant, bench_localization

    if args.frames <= 0:
        raise InputError(f"--frames: expected a positive number, got {args.frames}")
    placements = tuple(args.configs.split(",")) if args.configs else None
    if placements:
        from stairloc.benchmarks.localization import PLACEMENTS

        unknown = [p for p in placements if p not in PLACEMENTS]
        if unknown:
            raise InputError(f"--configs: unknown {', '.join(unknown)} (expected some of "
                             f"{', '.join(PLACEMENTS)})")
    precisions = _precision_list(args.precision) if args.precision else [None]
    variants = []
    for lines, precision in itertools.product(
            args.lines.split(",") if args.lines else [None], precisions):
        if lines == "bundle":
            if not args.bundle:
                raise InputError("--lines bundle: names the line model of --bundle; give one")
            lines = None
        one = argparse.Namespace(**{**vars(args), "lines": lines, "precision": precision})
        pipeline = _make_pipeline(one)
        models = {**_models_record(pipeline),
                  "lines_file": lines if lines and lines != "lsd" else None}
        label = pipeline.lines.name
        if lines and lines != "lsd":
            label += f" ({Path(lines).name})"
        if pipeline.detector is not None and not args.gt_roi:
            label += f", detector {pipeline.bundle.precision if pipeline.bundle else 'fp32'}"
        if label not in {v.label for v in variants}:  # e.g. LSD at two detector precisions
            variants.append(Variant(label, pipeline, models))  # with --gt-roi: one run
    frames = 2 if args.quick and args.frames == 10 else args.frames
    spec = BenchSpec(frames=frames, quick=args.quick, gt_roi=args.gt_roi, seed=args.seed,
                     placements=placements)
    record, table = bench_localization(variants, spec, args.json)
    print(table)
    if args.json:
        plots = [r["plot"] for r in record.get("variants", [record])]
        print(f"JSON: {args.json}; plots: {', '.join(plots)}")
    return 0


def cmd_bench_latency(args: argparse.Namespace) -> int:
    import os

    from stairloc.benchmarks.latency import bench_latency
    from stairloc.inference.pipeline import Pipeline

    if args.frames <= 0:
        raise InputError(f"--frames: expected a positive number, got {args.frames}")
    if args.repeat <= 0:
        raise InputError(f"--repeat: expected a positive number, got {args.repeat}")
    try:
        threads = [int(t) for t in args.threads.split(",")]
    except ValueError:
        raise InputError(f"--threads {args.threads}: expected numbers like 1,2") from None
    if any(t <= 0 for t in threads):
        raise InputError(f"--threads {args.threads}: expected positive thread counts")
    if args.no_spin:
        os.environ["STAIRLOC_ORT_SPIN"] = "0"
    if args.bundle:
        from stairloc.inference.bundle import read_manifest

        have = [p for p in ("fp32", "int8", "fp16")
                if p in read_manifest(args.bundle)["models"]["detector"]]
        if "fp16" in have and not _gpu_provider():
            have.remove("fp16")  # fp16 is for GPU execution providers
        precisions = _precision_list(args.precision) if args.precision else have

        def make(precision, n):
            return Pipeline.from_bundle(args.bundle, precision, n, args.config, args.lines)
    else:
        precisions = ["fp32"]

        def make(precision, n):
            return Pipeline.from_files(args.config, args.lines, args.detector, n)
    _, table = bench_latency(make, precisions, threads, args.frames, args.seed,
                             json_out=args.json, repeat=args.repeat)
    print(table)
    return 0


def _gpu_provider() -> bool:
    import onnxruntime

    return any(p in onnxruntime.get_available_providers()
               for p in ("CUDAExecutionProvider", "TensorrtExecutionProvider"))


def cmd_bench_synth(args: argparse.Namespace) -> int:
    from stairloc.benchmarks.render import bench_render

    if args.frames <= 0:
        raise InputError(f"--frames: expected a positive number, got {args.frames}")
    _, table = bench_render(tuple(args.configs.split(",")), args.frames, args.seed, args.json)
    print(table)
    return 0


def cmd_train(args: argparse.Namespace) -> int:
    _needs_torch()
    from stairloc.training.trainer import TrainArgs, train

    if args.resume is not None and args.resume is True:
        args.resume = str(Path(args.out) / "last.pt")
    targs = TrainArgs(data=args.data, cfg=args.cfg, weights=args.weights, img=args.img,
                      epochs=args.epochs, batch=args.batch, device=args.device, out=args.out,
                      hyp=args.hyp, seed=args.seed, workers=args.workers, sync_bn=args.sync_bn,
                      freeze_bn=args.freeze_bn, resume=args.resume, amp=args.amp)
    if not args.resume and not args.data:
        raise InputError("--data: give the dataset YAML (or --resume)")
    logging.getLogger("stairloc.training").setLevel(logging.INFO)  # one line per epoch
    result = train(targs)
    m = result["metrics"]
    summary = (f"mAP@0.5 {m['map50']:.3f}, mAP@0.5:0.95 {m['map50_95']:.3f}" if m else
               "no val split: best.pt is the lowest training loss")
    print(f"trained -> {result['out']}/last.pt, best.pt ({summary})")
    return 0


def cmd_val(args: argparse.Namespace) -> int:
    _needs_torch()
    from stairloc.training.validate import run_val

    metrics = run_val(args.data, args.weights, args.split, args.img, args.device, args.batch,
                      args.json, args.plots)
    print(metrics["table"])
    return 0


def cmd_detect(args: argparse.Namespace) -> int:
    from stairloc.inference.detect_images import detect_images
    from stairloc.inference.frames import image_files

    n_images, n_boxes = detect_images(args.weights, image_files(args.source), args.img,
                                      args.conf, args.iou, args.json, args.vis, args.device)
    print(f"{n_boxes} box(es) in {n_images} image(s) -> {args.json}")
    return 0


def cmd_export_detector(args: argparse.Namespace) -> int:
    _needs_torch()
    from stairloc.export.detector import export_detector

    report = export_detector(args.weights, args.out, args.img, args.dynamic)
    names = ", ".join(report.names[:6]) + (", ..." if len(report.names) > 6 else "")
    print(f"wrote {report.path}: input {report.img}x{report.img}, {len(report.names)} classes "
          f"({names}); onnxruntime vs torch: scores {report.max_abs_diff_scores:.1e}, boxes "
          f"{report.max_abs_diff_boxes_px:.1e} px; the same candidates above conf 0.25 "
          f"({report.detections} detection(s) on the check images)")
    return 0


def cmd_export_bundle(args: argparse.Namespace) -> int:
    _needs_torch()
    from stairloc.export.bundle import bundle_summary, export_bundle

    if args.detector == "default":
        from stairloc.inference.bundle import default_bundle

        args.detector = default_bundle()
        if args.detector is None:
            raise InputError("--detector default: this install has no default bundle "
                             "(make models builds one)")
    manifest = export_bundle(args.detector, args.out, args.mlsd, args.img, args.int8, args.calib,
                             args.half, args.dynamic, args.config)
    print(f"wrote bundle {args.out}: {bundle_summary(manifest)}; parity in "
          f"{Path(args.out) / 'parity.json'}")
    return 0


def cmd_augment_preview(args: argparse.Namespace) -> int:
    _needs_torch()
    from stairloc.training.preview import augment_preview

    path = augment_preview(args.data, args.out, args.hyp, args.img, args.n, args.seed,
                           args.split)
    print(f"augmented samples -> {path}")
    return 0


def cmd_convert(args: argparse.Namespace) -> int:
    from stairloc.data.label_import import import_coco, import_voc

    if args.format == "voc":
        names = args.names.split(",") if args.names else None
        yaml_path, report = import_voc(args.annotations, args.images, args.out, names, args.split)
    else:
        yaml_path, report = import_coco(args.annotations, args.images, args.out, args.split)
    for line in report.lines():
        log.warning("%s", line)
    print(f"{report.images} image(s), {report.boxes} box(es) -> {yaml_path}"
          + (f" ({sum(report.problems.values())} item(s) skipped, see above)"
             if report.problems else ""))
    return 0


def _add_bundle_args(p: argparse.ArgumentParser, several: bool = False) -> None:
    """--bundle and --precision; ``several``: --precision takes a comma-separated list
    (checked by :func:`_precision_list`)."""
    p.add_argument("--bundle", default=None, metavar="DIR",
                   help="a bundle from 'stairloc export bundle' (models + config, verified)")
    if several:
        p.add_argument("--precision", default=None, metavar="fp32|int8|fp16[,...]",
                       help="which of the bundle's models; several are compared")
    else:
        p.add_argument("--precision", default=None, choices=["fp32", "int8", "fp16"],
                       help="which of the bundle's models (default: the bundle's own)")


def _precision_list(arg: str) -> list[str]:
    """A comma-separated --precision value, each one checked."""
    from stairloc.inference.bundle import PRECISIONS

    out = arg.split(",")
    if any(p not in PRECISIONS for p in out):
        raise InputError(f"--precision {arg}: expected {', '.join(PRECISIONS[:-1])} or "
                         f"{PRECISIONS[-1]} (comma-separated to compare)")
    return out


def _add_frame_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--camera-height", type=float, default=None, metavar="H",
                   help="camera height above the floor under it, metres (enables height_m)")
    p.add_argument("--gravity", default=None, metavar="GX,GY,GZ",
                   help="gravity (down) in the camera frame; default 0,1,0 (camera +y); write "
                        "--gravity=-0.1,0.99,0 when the first value is negative")
    p.add_argument("--extrinsics", default=None, metavar="BASE_FROM_CAMERA.yaml",
                   help="camera pose in the robot base frame (z up): gives gravity and height")
    p.add_argument("--imu", default=None, metavar="QX,QY,QZ,QW",
                   help="camera orientation world_R_camera (world z up) from an IMU or SLAM; "
                        "write --imu=-0.1,... when the first value is negative")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="stairloc", description="Staircase localization from one RGB-D camera.")
    parser.add_argument("--version", action="version", version=f"stairloc {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress (INFO)")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("localize", help="localize a staircase in one RGB-D frame")
    p.add_argument("--rgb", required=True, help="colour image")
    p.add_argument("--depth", required=True,
                   help="aligned depth: 16-bit PNG (units of --depth-scale) or .npy (metres)")
    p.add_argument("--intrinsics", required=True, metavar="CAM.yaml",
                   help="fx fy cx cy width height, or a ROS camera_info YAML")
    p.add_argument("--depth-scale", type=float, default=0.001,
                   help="metres per depth unit of a PNG (default 0.001: millimetres)")
    p.add_argument("--roi", default=None, metavar="X0,Y0,X1,Y1",
                   help="region of interest in pixels (x1, y1 exclusive); overrides --detector")
    p.add_argument("--detector", default=None, metavar="DET.onnx",
                   help="YOLOv5-format stair detector ONNX giving the ROI")
    p.add_argument("--lines", default=None, metavar="MLSD.onnx|lsd",
                   help="line backend (default: the config's, 'lsd')")
    _add_bundle_args(p)
    _add_frame_args(p)
    p.add_argument("--config", default=None, help="pipeline YAML (default: configs/pipeline.yaml)")
    p.add_argument("--threads", type=int, default=None, help="onnxruntime intra-op threads")
    p.add_argument("--json", default=None, metavar="OUT.json", help="write the result here")
    p.add_argument("--vis", default=None, metavar="OUT.png", help="write an overlay image here")
    p.set_defaults(func=cmd_localize)

    p = sub.add_parser("lines", help="line segments of images, for debugging a line model")
    p.add_argument("--source", required=True, metavar="IMG|DIR")
    p.add_argument("--lines", default=None, metavar="MLSD.onnx|lsd")
    _add_bundle_args(p)
    p.add_argument("--roi", default=None, metavar="X0,Y0,X1,Y1")
    p.add_argument("--config", default=None)
    p.add_argument("--threads", type=int, default=None)
    p.add_argument("--json", required=True, metavar="OUT.json")
    p.set_defaults(func=cmd_lines)

    p = sub.add_parser("demo", help="render synthetic RGB-D staircases, localize, compare")
    p.add_argument("--out", default="runs/demo", help="output folder (default runs/demo)")
    p.add_argument("--lines", default=None, metavar="MLSD.onnx|lsd")
    _add_bundle_args(p)
    p.add_argument("--config", default=None)
    p.add_argument("--threads", type=int, default=None)
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=cmd_demo)

    p = sub.add_parser("synth", help="render synthetic RGB-D staircases with exact truth")
    p.add_argument("--config", required=True, metavar="configs/synth/NAME.yaml",
                   help="synth config: a YAML path, or a packaged name (indoor, outdoor)")
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument("--n", type=int, default=10, help="frames to render (default 10)")
    p.add_argument("--seed", type=int, default=0, help="seed of the first frame (then +1 each)")
    p.add_argument("--val-fraction", type=float, default=0.1,
                   help="share of frames in the YOLO dataset's val split (default 0.1)")
    p.add_argument("--no-pcd", action="store_true", help="do not write point clouds")
    p.set_defaults(func=cmd_synth)

    p = sub.add_parser("bench", help="benchmarks (print a table, write JSON)")
    bench = p.add_subparsers(dest="bench", required=True, metavar="WHAT")
    q = bench.add_parser("localization", help="the paper's Table I on synthetic frames")
    q.add_argument("--frames", type=int, default=10, help="frames per configuration (10)")
    q.add_argument("--quick", action="store_true",
                   help="two placements, indoor, level camera, 2 frames each")
    q.add_argument("--configs", default=None, metavar="NAME,...",
                   help="only these placements (1m-front, 3m-left, ...)")
    q.add_argument("--gt-roi", action="store_true", help="use the true box instead of a detector")
    q.add_argument("--detector", default=None, metavar="DET.onnx")
    q.add_argument("--lines", default=None, metavar="MLSD.onnx|lsd[,...]",
                   help="line backend ('bundle': the bundle's own); several, comma-separated, "
                        "are compared on the same frames")
    _add_bundle_args(q, several=True)
    q.add_argument("--config", default=None, help="pipeline YAML")
    q.add_argument("--threads", type=int, default=None)
    q.add_argument("--seed", type=int, default=1000)
    q.add_argument("--json", default=None, metavar="OUT.json",
                   help="write the record here (and OUT.md, OUT.png beside it)")
    q.set_defaults(func=cmd_bench_localization)
    q = bench.add_parser("latency", help="per-stage and end-to-end time on 640x480 frames")
    q.add_argument("--bundle", default=None, metavar="DIR")
    q.add_argument("--precision", default=None, metavar="fp32,int8,...",
                   help="default: every precision the bundle has (fp16 only with a GPU)")
    q.add_argument("--detector", default=None, metavar="DET.onnx")
    q.add_argument("--lines", default=None, metavar="MLSD.onnx|lsd")
    q.add_argument("--config", default=None)
    q.add_argument("--threads", default="1,2", metavar="N,...",
                   help="onnxruntime intra-op threads to try (default 1,2)")
    q.add_argument("--no-spin", action="store_true",
                   help="idle onnxruntime threads sleep instead of spinning")
    q.add_argument("--frames", type=int, default=50)
    q.add_argument("--repeat", type=int, default=1,
                   help="run each N times; report the median frames/s and the range")
    q.add_argument("--seed", type=int, default=0)
    q.add_argument("--json", default=None, metavar="OUT.json")
    q.set_defaults(func=cmd_bench_latency)
    q = bench.add_parser("synth", help="renderer speed (frames/s at the configs' size)")
    q.add_argument("--configs", default="indoor,outdoor", metavar="NAME,...")
    q.add_argument("--frames", type=int, default=20)
    q.add_argument("--seed", type=int, default=0)
    q.add_argument("--json", default=None, metavar="OUT.json")
    q.set_defaults(func=cmd_bench_synth)

    p = sub.add_parser("train", help="train or fine-tune the stair detector (needs [train])")
    p.add_argument("--data", default=None, metavar="DATA.yaml", help="YOLO dataset YAML")
    p.add_argument("--cfg", default=None, metavar="yolov5n|yolov5s|yolov5m|PATH",
                   help="architecture (default: the --weights' own, else yolov5n)")
    p.add_argument("--weights", default="", metavar="CKPT.pt|''",
                   help="start from these weights (official YOLOv5 or stairloc); '' = scratch")
    p.add_argument("--img", type=int, default=416, help="training image size (default 416)")
    p.add_argument("--epochs", type=int, default=30)
    p.add_argument("--batch", type=int, default=16, help="total batch over all processes")
    p.add_argument("--device", default="cpu", help="cpu, cuda or cuda:N")
    p.add_argument("--out", default="runs/train/exp", help="run folder (default runs/train/exp)")
    p.add_argument("--hyp", default=None, metavar="TRAIN.yaml",
                   help="training config (default configs/train.yaml)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workers", type=int, default=2, help="data loader processes")
    p.add_argument("--sync-bn", action="store_true", help="SyncBatchNorm across GPUs (DDP)")
    p.add_argument("--freeze-bn", action="store_true",
                   help="keep BatchNorm statistics fixed (fine-tuning with small batches)")
    p.add_argument("--amp", default="auto", choices=["auto", "on", "off"],
                   help="mixed precision: auto = fp16 on CUDA, bf16 on CPUs with native bf16")
    p.add_argument("--resume", nargs="?", const=True, default=None, metavar="LAST.pt",
                   help="continue a run exactly (default: OUT/last.pt)")
    p.set_defaults(func=cmd_train)

    p = sub.add_parser("val", help="mAP of a detector on a dataset split (needs [train])")
    p.add_argument("--data", required=True, metavar="DATA.yaml")
    p.add_argument("--weights", required=True, metavar="CKPT.pt")
    p.add_argument("--split", default="val", choices=["train", "val", "test"])
    p.add_argument("--img", type=int, default=None, help="default: the training size")
    p.add_argument("--batch", type=int, default=16)
    p.add_argument("--device", default="cpu")
    p.add_argument("--json", default=None, metavar="OUT.json")
    p.add_argument("--plots", default=None, metavar="DIR",
                   help="write pr_curve.png and confusion_matrix.png here")
    p.set_defaults(func=cmd_val)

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

    p = sub.add_parser("augment-preview", help="a grid of augmented training samples")
    p.add_argument("--data", required=True, metavar="DATA.yaml")
    p.add_argument("--out", required=True, metavar="GRID.png")
    p.add_argument("--hyp", default=None, metavar="TRAIN.yaml")
    p.add_argument("--img", type=int, default=416)
    p.add_argument("--n", type=int, default=16, help="samples (default 16)")
    p.add_argument("--split", default="train", choices=["train", "val", "test"])
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=cmd_augment_preview)

    p = sub.add_parser("convert", help="Pascal VOC XML or COCO JSON -> a YOLO dataset")
    p.add_argument("format", choices=["voc", "coco"])
    p.add_argument("--annotations", required=True,
                   metavar="XML_DIR|INSTANCES.json")
    p.add_argument("--images", required=True, metavar="DIR")
    p.add_argument("--out", required=True, metavar="DIR", help="writes labels/ and data.yaml")
    p.add_argument("--split", default="train", help="split name to write (default train)")
    p.add_argument("--names", default=None, metavar="A,B,...",
                   help="VOC: class names in id order (default: every name found, sorted)")
    p.set_defaults(func=cmd_convert)

    p = sub.add_parser("export", help="export models to ONNX (needs the [train] extra)")
    ex = p.add_subparsers(dest="what", required=True, metavar="WHAT")
    q = ex.add_parser("mlsd", help="official M-LSD-tiny weights -> one ONNX file")
    q.add_argument("--weights", required=True, metavar="PTH")
    q.add_argument("--out", required=True, metavar="FILE.onnx")
    q.add_argument("--img", type=int, default=512, help="input size (default 512)")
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
    q.set_defaults(func=cmd_export_bundle)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    for noisy in ("onnx_ir", "onnxscript", "torch.onnx"):
        logging.getLogger(noisy).setLevel(logging.WARNING)
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        return func(args)
    except StairlocError as exc:
        print(f"stairloc: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("stairloc: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
