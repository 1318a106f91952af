"""``stairloc train``, ``val`` and ``augment-preview``: the detector's training loop, its mAP on a
dataset split, and a look at what the augmentations do (all need the [train] extra)."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from stairloc.cli.args import add_bundle_args, needs_torch
from stairloc.inference.common.errors import InputError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("train", help="train or fine-tune the stair detector (needs [train])")
    p.add_argument("--data", default=None, metavar="DATA.yaml", help="YOLO dataset YAML")
    p.add_argument("--cfg", default=None, metavar="yolov5n|yolov5s|yolov5m|PATH",
                   help="architecture (default: the --weights' own, else yolov5n)")
    p.add_argument("--weights", default="", metavar="CKPT.pt|''",
                   help="start from these weights (official YOLOv5 or stairloc); '' = scratch")
    p.add_argument("--img", type=int, default=416, help="training image size (default 416)")
    p.add_argument("--epochs", type=int, default=30)
    p.add_argument("--batch", "--batch-size", dest="batch", type=int, default=16,
                   help="total batch over all processes")
    p.add_argument("--device", default="cpu", help="cpu, cuda, cuda:N or N (= cuda:N)")
    p.add_argument("--out", default="runs/train/exp",
                   help="run folder (default runs/train/exp); an existing one becomes exp2, "
                        "exp3, ... unless --exist-ok")
    p.add_argument("--exist-ok", action="store_true",
                   help="write into --out even if it exists (its checkpoints are replaced)")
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

    p = sub.add_parser("val", help="mAP of a detector on a dataset split (a checkpoint needs "
                                   "[train]; an ONNX file or a bundle does not)")
    p.add_argument("--data", required=True, metavar="DATA.yaml")
    p.add_argument("--weights", default=None, metavar="CKPT.pt|DET.onnx",
                   help="a checkpoint, or an exported ONNX detector")
    add_bundle_args(p)
    p.add_argument("--split", default="val", choices=["train", "val", "test"])
    p.add_argument("--img", type=int, default=None, help="default: the training size")
    p.add_argument("--batch", "--batch-size", dest="batch", type=int, default=16)
    p.add_argument("--device", default="cpu", help="cpu, cuda, cuda:N or N (= cuda:N)")
    p.add_argument("--json", default=None, metavar="OUT.json")
    p.add_argument("--plots", default=None, metavar="DIR",
                   help="write pr_curve.png and confusion_matrix.png here")
    p.add_argument("--protocol", default="stairloc", choices=["stairloc", "yolov5"],
                   help="stairloc: COCO-style matching and AP (the project's numbers); yolov5: "
                        "multi-label NMS, IoU-ordered matching and interpolated AP as "
                        "YOLOv5's val.py, to compare with numbers it printed")
    p.set_defaults(func=cmd_val)

    p = sub.add_parser("augment-preview", help="a grid of augmented training samples")
    p.add_argument("--data", required=True, metavar="DATA.yaml")
    p.add_argument("--out", required=True, metavar="GRID.png")
    p.add_argument("--hyp", default=None, metavar="TRAIN.yaml")
    p.add_argument("--img", type=int, default=416)
    p.add_argument("--n", type=int, default=16, help="samples (default 16)")
    p.add_argument("--split", default="train", choices=["train", "val", "test"])
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=cmd_augment_preview)


def cmd_train(args: argparse.Namespace) -> int:
    needs_torch()
    from stairloc.training.trainer import TrainArgs, increment_run_folder, train

    if args.resume is not None and args.resume is True:
        args.resume = str(Path(args.out) / "last.pt")
    if not args.resume:
        out = increment_run_folder(args.out, args.exist_ok)
        if str(out) != str(args.out):
            print(f"{args.out} exists: this run writes to {out} (--exist-ok reuses {args.out})")
        args.out = str(out)
    targs = TrainArgs(data=args.data, cfg=args.cfg, weights=args.weights, img=args.img,
                      epochs=args.epochs, batch=args.batch, device=args.device, out=args.out,
                      hyp=args.hyp, seed=args.seed, workers=args.workers, sync_bn=args.sync_bn,
                      freeze_bn=args.freeze_bn, resume=args.resume, amp=args.amp)
    if not args.resume and not args.data:
        raise InputError("--data: give the dataset YAML (or --resume)")
    logging.getLogger("stairloc.training").setLevel(logging.INFO)  # one line per epoch
    result = train(targs)
    m, best = result["metrics"], result.get("best")
    if m and best:
        summary = (f"last epoch mAP@0.5 {m['map50']:.3f}, mAP@0.5:0.95 {m['map50_95']:.3f}; "
                   f"best.pt is epoch {best['epoch']}: mAP@0.5 {best['map50']:.3f}, "
                   f"mAP@0.5:0.95 {best['map50_95']:.3f}")
    else:
        summary = "no val split: best.pt is the lowest training loss"
    print(f"trained -> {result['out']}/last.pt, best.pt ({summary})")
    return 0


def cmd_val(args: argparse.Namespace) -> int:
    from stairloc.training.validate import is_onnx_source, run_val

    if args.weights is None and args.bundle is None:
        raise InputError("stairloc val: give --weights CKPT.pt|DET.onnx or --bundle DIR|default")
    if not is_onnx_source(args.weights, args.bundle):
        needs_torch()
    metrics = run_val(args.data, args.weights, args.split, args.img, args.device, args.batch,
                      args.json, args.plots, args.protocol, args.bundle, args.precision)
    print(metrics["table"])
    return 0


def cmd_augment_preview(args: argparse.Namespace) -> int:
    needs_torch()
    from stairloc.training.preview import augment_preview

    path = augment_preview(args.data, args.out, args.hyp, args.img, args.n, args.seed,
                           args.split)
    print(f"augmented samples -> {path}")
    return 0
